"""`mole video`: an MP4 of a finished trial, replayed from its artefacts.

Nothing is simulated again: each frame puts MuJoCo in the state the step's observation records
(``MujocoEnv.show_state``, under the step's true task) and renders it, so the video shows exactly
the trial that ran. A caption strip under each frame gives the time, the true task, the component
that planned and the return so far. Encoding is ffmpeg's H.264 through ``imageio-ffmpeg``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from mole_cli.errors import MoleError
from mole_cli.io.artefacts import CONFIG_NAME, STEPS_NAME, SUMMARY_NAME
from mole_cli.runtime import read_config_file
from tasks.base import PAPER_HEIGHTS

DEFAULT_FPS = 25  # frames per second of the video; the trial's steps are sampled to play in real time
DEFAULT_SIZE = (480, 320)  # width, height of the rendered scene (the caption strip is added below)
CAPTION_HEIGHT = 28  # pixels
_CAPTION_BG, _CAPTION_FG = (20, 20, 20), (235, 235, 235)


def caption(t: int, dt: float, task: str, active: int, ret: float) -> str:
    """The caption strip's text for one step."""
    return f"t {t * dt:6.2f} s   task {task}   component {active}   return {ret:8.1f}"


def _caption_font():
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=16)
    except TypeError:  # Pillow < 10.1 has one fixed-size default font
        return ImageFont.load_default()


def _caption_strip(text: str, width: int, font) -> np.ndarray:
    from PIL import Image, ImageDraw

    strip = Image.new("RGB", (width, CAPTION_HEIGHT), _CAPTION_BG)
    ImageDraw.Draw(strip).text((8, 5), text, fill=_CAPTION_FG, font=font)
    return np.asarray(strip)


def _run_config(run_dir: Path) -> dict:
    """The finished run's config: its config.json, or the copy in summary.json (older runs)."""
    if not run_dir.is_dir():
        raise MoleError(f"{run_dir} is not a run directory (give the folder that holds summary.json)")
    if not (run_dir / SUMMARY_NAME).exists() or not (run_dir / STEPS_NAME).exists():
        raise MoleError(f"{run_dir} holds no finished trial (summary.json and steps.parquet); "
                        "a video needs a finished run")
    if (run_dir / CONFIG_NAME).exists():
        return read_config_file(run_dir / CONFIG_NAME)
    try:
        return json.loads(read_config_file(run_dir / SUMMARY_NAME)["config"])
    except (KeyError, TypeError, ValueError) as err:
        raise MoleError(f"cannot read the run's config in {run_dir}: {err}") from None


def render_video(run_dir: Path, out: Path | None = None, fps: int = DEFAULT_FPS,
                 size: tuple[int, int] = DEFAULT_SIZE, overwrite: bool = False) -> tuple[Path, int]:
    """Write the MP4 of the trial in ``run_dir``; returns its path and frame count."""
    import pyarrow.parquet as pq

    import tasks
    from mole_cli.runtime import check_output_file

    run_dir = Path(run_dir)
    out = Path(out) if out is not None else run_dir / "video.mp4"
    if out.suffix.lower() != ".mp4":
        raise MoleError(f"video output must be an .mp4 file, got {out}")
    if out.exists() and not overwrite:
        raise MoleError(f"{out} already exists; pass --force to overwrite it or choose another --out")
    if fps < 1:
        raise MoleError(f"--fps must be a positive integer, got {fps}")
    if min(size) < 16 or max(size) > 4096:
        raise MoleError(f"video size must be 16-4096 pixels a side, got {size[0]} x {size[1]}")
    cfg = _run_config(run_dir)
    spec = tasks.ENVS[cfg["env"]]
    if not hasattr(spec.env_class, "show_state"):
        raise MoleError(f"env {cfg['env']} does not render; a video needs a MuJoCo robot "
                        f"({', '.join(n for n, s in tasks.ENVS.items() if hasattr(s.env_class, 'show_state'))})")
    try:
        import imageio_ffmpeg
    except ImportError:
        raise MoleError("mole video needs imageio-ffmpeg: pip install 'mole[video]'") from None
    schedule = spec.schedule(cfg["schedule"], cfg["family"], steps=cfg["steps"])
    env = spec.make(cfg["family"], schedule, render_mode="rgb_array", control_dt=cfg["control_dt"],
                    heights=cfg.get("heights") or PAPER_HEIGHTS,  # as the run observed them
                    width=size[0], height=size[1])
    env.reset(seed=0)  # builds the schedule's world (terrain); the states come from the run
    steps = pq.read_table(run_dir / STEPS_NAME, columns=["t", "obs", "segment", "task", "active", "cum_reward"])
    stride = max(1, round(1.0 / (env.dt * fps)))
    rows = range(0, steps.num_rows, stride)
    tmp = out.with_name(f".{out.name}.partial")
    check_output_file(out, force=True)  # not a directory, in a folder that can be written
    writer = imageio_ffmpeg.write_frames(str(tmp), (size[0], size[1] + CAPTION_HEIGHT), fps=fps,
                                         codec="libx264", pix_fmt_out="yuv420p", macro_block_size=1,
                                         output_params=["-f", "mp4"])
    columns = {name: steps.column(name) for name in steps.column_names}
    font, segment = _caption_font(), None
    try:
        writer.send(None)  # start ffmpeg
        for i in rows:
            obs = np.asarray(columns["obs"][i].as_py(), dtype=np.float64)
            now = columns["segment"][i].as_py()
            env.show_state(obs, schedule.segments[now].task if now != segment else None)  # a task once per segment
            segment = now
            frame = env.render()
            text = caption(columns["t"][i].as_py(), env.dt, columns["task"][i].as_py(),
                           columns["active"][i].as_py(), columns["cum_reward"][i].as_py())
            writer.send(np.ascontiguousarray(np.concatenate([frame, _caption_strip(text, size[0], font)], axis=0)))
        writer.close()
    except BaseException:
        writer.close()
        tmp.unlink(missing_ok=True)
        raise
    finally:
        env.close()
    os.replace(tmp, out)
    return out, len(rows)

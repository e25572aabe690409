"""`mole video`: a finished trial replayed from its artefacts as an MP4 that a decoder reads back."""

from __future__ import annotations

import json

import imageio_ffmpeg
import numpy as np
import pytest

import tasks
from mole_cli.cli import main
from mole_cli.report.video import CAPTION_HEIGHT, caption

STEPS = 12


def _mole(args, capsys=None):
    with pytest.raises(SystemExit) as exit_info:
        main(args)
    return exit_info.value.code


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A short k-shot trial of each MuJoCo robot with its shipped prior (a cheap planner: only the
    artefacts matter here)."""
    root = tmp_path_factory.mktemp("video")
    out = {}
    for env, schedule in (("cheetah", "alternate100"), ("crawler", "normal")):
        out[env] = root / env
        code = _mole(["trial", "--env", env, "--schedule", schedule, "--method", "kshot", "--steps", str(STEPS),
                      "--planner", "rs", "--candidates", "20", "--horizon", "2", "--out", str(out[env])])
        assert code == 0
    return out


@pytest.mark.parametrize("env", ["cheetah", "crawler"])
def test_video_has_one_frame_per_sampled_step_and_shows_the_recorded_states(runs, env, tmp_path, capsys):
    video = tmp_path / f"{env}.mp4"
    assert _mole(["video", str(runs[env]), "--out", str(video), "--fps", "100", "--width", "160",
                  "--height", "120"]) == 0  # 100 fps at 100 Hz control: every step is a frame
    assert capsys.readouterr().out.strip() == str(video)
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(video))
    assert frames == STEPS
    reader = imageio_ffmpeg.read_frames(str(video))
    assert next(reader)["size"] == (160, 120 + CAPTION_HEIGHT)
    first = np.frombuffer(next(reader), dtype=np.uint8).reshape(120 + CAPTION_HEIGHT, 160, 3)
    assert first[:120].std() > 5  # a rendered scene, not a blank frame
    # the replay puts the simulator exactly where the run's observation says
    import pyarrow.parquet as pq

    row = pq.read_table(runs[env] / "steps.parquet", columns=["obs"]).column("obs")[5].as_py()
    cfg = json.loads((runs[env] / "config.json").read_text())
    sim = tasks.ENVS[env].make(cfg["family"], cfg["schedule"], render_mode="rgb_array")
    sim.reset(seed=0)
    sim.show_state(np.asarray(row))
    np.testing.assert_allclose(sim._observe(), row, atol=1e-9)


def test_half_speed_samples_every_other_step_and_captions_say_what_ran(runs, tmp_path):
    video = tmp_path / "slow.mp4"
    assert _mole(["video", str(runs["cheetah"]), "--out", str(video), "--fps", "50", "--width", "64",
                  "--height", "48"]) == 0
    assert imageio_ffmpeg.count_frames_and_secs(str(video))[0] == STEPS // 2
    assert caption(150, 0.01, "sign-negative", 1, 12.34) == (
        "t   1.50 s   task sign-negative   component 1   return     12.3")


def test_bad_video_requests_are_one_line_errors_and_nothing_is_overwritten(runs, tmp_path, capsys):
    taken = tmp_path / "taken.mp4"
    taken.write_bytes(b"keep")
    cases = [
        (["video", str(runs["cheetah"]), "--out", str(taken)], "already exists; pass --force"),
        (["video", str(tmp_path / "nope")], "is not a run directory"),
        (["video", str(runs["cheetah"]), "--out", str(tmp_path / "a.avi")], "must be an .mp4 file"),
        (["video", str(runs["cheetah"]), "--fps", "0", "--out", str(tmp_path / "b.mp4")], "--fps must be"),
        (["video", str(runs["cheetah"]), "--out", str(tmp_path / "folder.mp4"), "--force"], "is a directory"),
        (["video", str(runs["cheetah"]), "--out", str(taken / "x.mp4")], "is a file; give a directory"),
    ]
    (tmp_path / "folder.mp4").mkdir()
    for args, fragment in cases:
        assert _mole(args) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and fragment in err[0], err
    assert taken.read_bytes() == b"keep"
    assert not (tmp_path / "b.mp4").exists() and not list(tmp_path.glob(".*.partial"))

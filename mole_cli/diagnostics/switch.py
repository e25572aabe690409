"""After a task switch, how long may a planner act on the old task's dynamics before the robot falls?

An online learner needs some steps of the new task's data before its model knows the switch
happened; until then it plans with what held before. ``stale`` measures what that costs, with
everything else perfect: MPC with the true simulator as its model (the locomotion diagnostics'
oracle), except that for the first D steps after the switch the candidates are simulated under
the task *before* the switch, then under the task in force. It starts from the physics state a
recorded trial was in at its switch (the observation restored: both robots observe qpos, then
qvel), so speed and posture are what the learned method had there; the trial's own outcome over
the same steps is the first row.

    python -m mole_cli.diagnostics.switch stale --run RUN_DIR [--at STEP] --delays 0,10,25,50 --steps 300

Per row: upright share, first fall (steps after the switch; none if it never fell), the reported
return and forward progress over the steps, and the largest tilt from level (rad).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np
import typer

from mole_cli.config import DEFAULT_PLANNER
from mole_cli.diagnostics import emit_table, run_cli
from mole_cli.errors import MoleError

app = typer.Typer(add_completion=False, no_args_is_help=True,
                  help="Planning on the old task's dynamics after a switch: what it costs.")


@app.callback()
def _group() -> None:
    """Keep ``stale`` a named subcommand (Typer folds a one-command app into its command)."""


def parse_delays(text: str) -> list[int]:
    """``"0,10,25"`` -> [0, 10, 25]: whole steps, none negative."""
    try:
        delays = [int(d) for d in text.split(",") if d.strip()]
    except ValueError:
        raise MoleError(f"--delays must be whole steps separated by commas, e.g. 0,10,25; got {text!r}") from None
    if not delays or min(delays) < 0:
        raise MoleError(f"--delays must be one or more whole steps >= 0, e.g. 0,10,25; got {text!r}")
    return delays


def load_run(run_dir: Path) -> tuple[dict, np.ndarray, list[str], np.ndarray]:
    """A recorded trial's config, observations (T, S; float64), task names and rewards."""
    import pyarrow.parquet as pq

    run_dir = Path(run_dir)
    if not (run_dir / "steps.parquet").is_file() or not (run_dir / "config.json").is_file():
        raise MoleError(f"{run_dir} has no steps.parquet and config.json; give a trial's output directory")
    config = json.loads((run_dir / "config.json").read_text())
    table = pq.read_table(run_dir / "steps.parquet", columns=["obs", "task", "reward"]).to_pydict()
    return (config, np.asarray(table["obs"], dtype=np.float64), [str(t) for t in table["task"]],
            np.asarray(table["reward"], dtype=np.float64))


def _tilt(env, obs: np.ndarray) -> float:
    """Rotation from level (rad): the crawler's torso axis from vertical; the cheetah's pitch, which
    is unwrapped, so a full turn over shows as more than π."""
    names = list(env.obs_names)
    if "up_z" in names:
        return math.acos(max(-1.0, min(1.0, float(obs[names.index("up_z")]))))
    return abs(float(obs[names.index("rooty")]))


def _outcome(env, obs: np.ndarray, rewards: np.ndarray, heading: float) -> dict:
    """Upright share, first fall, return, progress along ``heading`` and largest tilt of a path
    of observations (steps + 1, S) with its rewards (steps,)."""
    from mole_cli.diagnostics.locomotion import com_xy

    up = np.asarray(env.upright(obs[1:]), dtype=bool)
    d = com_xy(env, obs[-1]) - com_xy(env, obs[0])
    return dict(upright=float(up.mean()), first_fall=int(np.argmin(up)) if not up.all() else "none",
                ret=float(rewards.sum()), progress_m=float(d[0] * math.cos(heading) + d[1] * math.sin(heading)),
                max_tilt=max(_tilt(env, o) for o in obs[1:]))


def stale_episode(env_name: str, family: str, before: str, after: str, start_obs: np.ndarray, delay: int,
                  steps: int, seed: int, n_candidates: int | None = None, planner: str = DEFAULT_PLANNER,
                  score: str = "shaped") -> dict:
    """``steps`` steps of task ``after`` from ``start_obs``; the true-simulator planner simulates
    task ``before`` for the first ``delay`` of them."""
    import tasks
    from mole_cli.diagnostics.locomotion import OraclePlanner
    from mole_cli.planning.planner import planner_config

    truth = tasks.ENVS[env_name].make(family, f"{after}:{steps}", max_steps=steps)
    stale = tasks.ENVS[env_name].make(family, f"{before}:{steps}", max_steps=steps)
    truth.reset(seed=seed)
    stale.reset(seed=seed)
    obs = truth.show_state(start_obs)
    if not np.allclose(obs, start_obs, atol=1e-6):
        raise MoleError(f"the {env_name}'s observation does not restore its physics state (qpos, qvel first)")
    planner = OraclePlanner(truth, planner_config(planner, n_candidates=n_candidates), seed, score)
    path, rewards, t0 = [obs], [], time.perf_counter()
    for t in range(steps):
        planner.belief = stale if t < delay else None
        obs, reward, *_ = truth.step(planner(obs))
        path.append(obs)
        rewards.append(reward)
    row = _outcome(truth, np.array(path), np.array(rewards), float(truth.current_command().get("heading", 0.0)))
    row["wall_s"] = time.perf_counter() - t0
    return row


@app.command()
def stale(run: Path = typer.Option(..., "--run", help="A recorded trial's output directory."),
          at: int | None = typer.Option(None, "--at", help="The switch to start from [default: the run's first]."),
          delays: str = typer.Option("0,10,25,50,100", help="Steps the planner simulates the old task for."),
          steps: int = typer.Option(300, help="Steps after the switch."),
          seed: int = 0, candidates: int | None = None,
          planner: str = typer.Option(DEFAULT_PLANNER, help="rs, cem or mppi"),
          json_out: Path | None = typer.Option(None, "--json")) -> None:
    """From a recorded trial's switch: the trial's own outcome, then the true-simulator planner
    on the old task's dynamics for each of D steps."""
    import tasks
    from mole_cli.options import check_seed
    from mole_cli.report.analysis import task_switches

    wanted = parse_delays(delays)
    if steps < 1:
        raise MoleError(f"--steps must be >= 1, got {steps}")
    check_seed(seed)
    config, obs, names, rewards = load_run(run)
    spec = tasks.ENVS[config["env"]]
    family = spec.families[config["family"]]
    if family.axis != "time":
        raise MoleError(f"family {config['family']!r} changes along x, not in time; "
                        f"families with time switches: {', '.join(n for n, f in spec.families.items() if f.axis == 'time')}")
    switches = [t for t, _ in task_switches(names)]
    if not switches:
        raise MoleError(f"{run} has no task switch")
    at = switches[0] if at is None else at
    if at not in switches:
        raise MoleError(f"--at {at} is not a switch of {run}; its switches: {', '.join(map(str, switches))}")
    before, after = names[at - 1], names[at]
    head = dict(run=str(run), at=at, switch=f"{before}->{after}")
    env = spec.make(config["family"], f"{after}:{steps}")
    end = min(len(obs) - 1, at + steps)
    heading = float(family.tasks[after].command.get("heading", 0.0))
    rows = [dict(head, planner="recorded", delay="-", **_outcome(env, obs[at:end + 1], rewards[at:end], heading),
                 wall_s="-")]
    for d in wanted:
        rows.append(dict(head, planner="oracle", delay=d,
                         **stale_episode(config["env"], config["family"], before, after, obs[at], d, steps, seed,
                                         candidates, planner)))
    emit_table(rows, json_out)


def main() -> None:
    run_cli(lambda: app(standalone_mode=True))


if __name__ == "__main__":
    main()

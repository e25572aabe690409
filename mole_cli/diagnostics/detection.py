"""Does MOLe's mixture find the tasks? Replayed offline on recorded trials, many settings at once.

A trial's ``steps.parquet`` holds every observation and action, so the transitions a trial saw
can be fed again to the online mixture without planning or simulating: the same windows, the
same updates, any mixture setting, in seconds instead of minutes. The data are those of the
recorded run (its planner's states), so the replay measures detection on a fixed stream, not the
closed loop where the chosen component also changes what the robot does next.

Per setting and run it reports the task-matching accuracy (best one-to-one task -> component
map), the components opened, the switches of the planning component, and the prequential
one-step loss (the planning component's normalised MSE on each transition before it is learned
from), the number that matters for control whatever the components mean.

    python -m mole_cli.diagnostics.detection RUN_DIR... --prior P --k 16 \\
        --grid "sigma2=1|4;score_window=1|4" [--mixture alpha=0.1] [--json out.json]
"""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import torch
import typer

from mole_cli.diagnostics import emit_table, run_cli
from mole_cli.errors import MoleError
from mole_cli.learning.action_gain import GAIN_LR, PAPER_ADAPT, check_adapt


def load_stream(run_dir: Path) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Observations (T, S), actions (T, A) and task names (T,) of a recorded trial."""
    import pyarrow.parquet as pq

    path = Path(run_dir) / "steps.parquet"
    if not path.is_file():
        raise MoleError(f"{run_dir} has no steps.parquet; give a trial's output directory")
    table = pq.read_table(path, columns=["obs", "action", "task"]).to_pydict()
    return (np.asarray(table["obs"], dtype=np.float32), np.asarray(table["action"], dtype=np.float32),
            [str(t) for t in table["task"]])


def parse_grid(text: str) -> list[dict[str, str]]:
    """``"a=1|2;b=x"`` -> every combination as {"a": "1", "b": "x"}, ...; "" -> [{}]."""
    axes = []
    for item in filter(None, (x.strip() for x in text.split(";"))):
        key, sep, values = item.partition("=")
        if not sep or not values:
            raise MoleError(f"bad grid axis {item!r}; form key=v1|v2 (axes separated by ;)")
        axes.append([(key.strip(), v.strip()) for v in values.split("|")])
    return [dict(combo) for combo in itertools.product(*axes)] if axes else [{}]


def grid_settings(mixture: str, point: dict[str, str]) -> dict:
    """The fixed ``--mixture`` settings with one grid point's on top, validated together (a grid
    value may need a fixed one, e.g. adapt_from_change a detector)."""
    from mole_cli.online.mixture_config import parse_mixture_settings

    return parse_mixture_settings(mixture, ",".join(f"{a}={b}" for a, b in point.items()))


def replay(obs: np.ndarray, actions: np.ndarray, task_names: list[str], model, prior, *, k: int,
           lr, mixture: dict, method: str = "mole", adapt: str = PAPER_ADAPT, gain_lr: float = GAIN_LR,
           max_grad_norm: float | None = None) -> dict:
    """Feed a recorded stream to an online method (MOLe's mixture by default), adapting what
    ``adapt`` names (``learning.action_gain``); what it detected and how well it predicted."""
    from mole_cli.learning.transitions import Transitions
    from mole_cli.planning.agent import make_agent
    from mole_cli.report.analysis import detected_switches, task_matching

    agent = make_agent(model, prior, method, -np.ones(actions.shape[1]), np.ones(actions.shape[1]), seed=0,
                       k=k, lr=lr, mixture=mixture, adapt=adapt, gain_lr=gain_lr, max_grad_norm=max_grad_norm)
    active, labels, preq = [], [], []
    for t in range(len(obs) - 1):
        one = Transitions(*(torch.as_tensor(a[None]) for a in (obs[t], actions[t], obs[t + 1])))
        with torch.no_grad():
            preq.append(float(model.loss(agent.method.params_for_planning(), one)))
        agent.observe(obs[t], actions[t], obs[t + 1])
        if agent.last_update is not None:
            active.append(agent.last_update.active)
            labels.append(task_names[t])
    accuracy, mapping = task_matching(labels, active)
    switches = detected_switches(active)
    offset = len(task_names) - 1 - len(active)  # steps before the first update
    mixture_ = getattr(getattr(agent.method, "inner", agent.method), "mixture", None)
    return dict(matching=accuracy, components=mixture_.n_components if mixture_ else 1,
                planned_with=len(set(active)), switches=len(switches),
                first_switches=" ".join(str(s + offset) for s, _, _ in switches[:6]),
                preq_loss=float(np.mean(preq)), preq_median=float(np.median(preq)),
                trace=run_lengths(active, offset))


def run_lengths(active: list[int], offset: int = 0, limit: int = 40) -> str:
    """``"c0@0-526 c1@527-1007 ..."``: which component planned over which steps (first ``limit`` runs)."""
    out, start = [], 0
    for t in range(1, len(active) + 1):
        if t == len(active) or active[t] != active[start]:
            out.append(f"c{active[start]}@{start + offset}-{t - 1 + offset}")
            start = t
    return " ".join(out[:limit]) + (" ..." if len(out) > limit else "")


app = typer.Typer(add_completion=False, help=__doc__)


@app.command()
def main(runs: list[Path] = typer.Argument(..., help="trial output directories (with steps.parquet)"),
         prior: Path = typer.Option(..., help="MAML prior (.safetensors) the mixture starts from"),
         k: int = typer.Option(0, help="window K [default: the prior's training K]"),
         lr: float = typer.Option(0.0, help="M step and proposal step [default: the prior's η]"),
         method: str = typer.Option("mole", help="online method to replay (kshot, continued: references)"),
         adapt: str = typer.Option(PAPER_ADAPT, help="what the online steps adapt: network, gains or both"),
         gain_lr: float = typer.Option(GAIN_LR, help="step size of the actuator gains (adapt gains or both)"),
         mixture: str = typer.Option("", help="fixed mixture settings key=value,..."),
         max_grad_norm: float = typer.Option(0.0, help="clip every online step's gradient norm [default 0: no clipping]"),
         grid: str = typer.Option("", help="settings to sweep: key=v1|v2;key=v1|v2 (mixture keys, k, max_grad_norm)"),
         trace: bool = typer.Option(False, help="print which component planned over which steps"),
         json_out: Path = typer.Option(None, "--json", help="also write the rows as JSON")) -> None:
    from mole_cli.io.checkpoint import load_model, training_settings

    check_adapt(adapt)
    params, model, meta = load_model(prior)
    trained = training_settings(meta)
    streams = [(r, *load_stream(r)) for r in runs]
    rows = []
    for point in parse_grid(grid):
        point = dict(point)
        k_here = int(point.pop("k", k or trained["k"]))
        clip = float(point.pop("max_grad_norm", max_grad_norm)) or None  # 0 or "0": no clipping
        settings = grid_settings(mixture, point)
        eta = lr or trained["inner_lr"]
        for run, obs, actions, names in streams:
            res = replay(obs, actions, names, model, params, k=k_here, lr=eta, mixture=settings, method=method,
                         adapt=adapt, gain_lr=gain_lr, max_grad_norm=clip)
            runs_text = res.pop("trace")
            rows.append(dict(run=Path(run).name, method=method, adapt=adapt, k=k_here, max_grad_norm=clip or 0.0,
                             settings=",".join(f"{a}={b}" for a, b in settings.items()) or "(default)", **res))
            print(rows[-1], flush=True)
            if trace:
                print("  planned with:", runs_text, flush=True)
    emit_table(rows, json_out)


if __name__ == "__main__":
    run_cli(app)

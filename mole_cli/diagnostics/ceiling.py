"""Is there anything to adapt to? The most a task's own data can teach a model, on held-out tasks.

MOLe's step from the prior can only gain what a task's transitions say that the model does not
already know. This measures that ceiling with no meta-learning in it: on each held-out rollout
(the same unseen training-distribution tasks and k-shot MPC rollouts as ``adaptation held-out``)
``blocks`` query blocks of M transitions are held out and the model is fine-tuned with Adam on
every other transition of the same task, far more data and steps than one step from K. The query
loss after, over the loss before (per step size and step count), is the ratio a perfect
adaptation from that model would approach. Where the plain model's ratio is near 1 or above, the
family's tasks leave nothing in its data to learn, and "one step from the prior beats the plain
model" cannot hold on it.

    python -m mole_cli.diagnostics.ceiling --env cheetah --family slopes --json ceiling.json
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np
import torch
import typer

from mole_cli.diagnostics import PRECISION_OPT, run_cli
from mole_cli.errors import MoleError
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.learning.functional import Params
from mole_cli.learning.model import DynamicsModel
from mole_cli.learning.transitions import Transitions
from mole_cli.runtime import resolve_precision

#: Adam step sizes and step counts of the task fit: the grid is reported whole, its best point
#: (chosen on the query) is an optimistic bound.
FIT_LRS = (1e-4, 3e-4, 1e-3)
FIT_STEPS = (50, 200)


def fine_tune(model: DynamicsModel, params: Params, batch: Transitions, lr: float,
              checkpoints: Sequence[int]) -> Iterator[tuple[int, Params]]:
    """Full-batch Adam on ``batch`` from a copy of ``params``; yields (steps, params) at each checkpoint."""
    p = {n: v.detach().clone().requires_grad_(True) for n, v in params.items()}
    opt = torch.optim.Adam(p.values(), lr=lr)
    for i in range(1, max(checkpoints) + 1):
        opt.zero_grad()
        model.loss(p, batch).backward()
        opt.step()
        if i in checkpoints:
            yield i, {n: v.detach() for n, v in p.items()}


def split_blocks(t: Transitions, blocks: int, m: int, generator: torch.Generator) -> tuple[Transitions, Transitions]:
    """(fit, query): ``blocks`` disjoint blocks of ``m`` consecutive transitions as the query, the rest to fit."""
    n = t.obs.shape[0]
    if n // m < blocks + 1:
        raise MoleError(f"a rollout of {n} transitions holds fewer than {blocks + 1} blocks of {m}; "
                        f"collect longer rollouts or lower --blocks")
    starts = torch.randperm(n // m, generator=generator)[:blocks] * m
    mask = torch.zeros(n, dtype=torch.bool)
    for s in starts.tolist():
        mask[s:s + m] = True
    return (Transitions(t.obs[~mask], t.action[~mask], t.next_obs[~mask]),
            Transitions(t.obs[mask], t.action[mask], t.next_obs[mask]))


def task_fit(model: DynamicsModel, params: Params, buf: RolloutBuffer, m: int = 16, blocks: int = 4,
             lrs: Sequence[float] = FIT_LRS, steps: Sequence[int] = FIT_STEPS, seed: int = 1) -> dict[str, dict[str, float]]:
    """Mean held-out query loss over rollouts, unfitted ("none") and after each (lr, steps) fit:
    ``same`` fits each rollout's own other transitions, ``other`` those of the next rollout (another
    task, same policy): what ``same`` gains beyond ``other`` is what the task itself teaches, the
    rest is the rollouts' state distribution, which any online learner also picks up."""
    gen = torch.Generator().manual_seed(seed)
    splits = [split_blocks(r.transitions(), blocks, m, gen) for r in buf.rollouts]
    if len(splits) < 2:
        raise MoleError(f"the task fit needs at least 2 rollouts (one to fit another task on); got {len(splits)}")
    keys = [f"lr={lr:g},steps={n}" for lr in lrs for n in sorted(steps)]
    before: list[float] = []
    after: dict[str, dict[str, list[float]]] = {kind: {key: [] for key in keys} for kind in ("same", "other")}
    for i, (fit, query) in enumerate(splits):
        with torch.no_grad():
            before.append(float(model.loss(params, query)))
        for kind, data in (("same", fit), ("other", splits[(i + 1) % len(splits)][0])):
            for lr in lrs:
                for n, fitted in fine_tune(model, params, data, lr, sorted(steps)):
                    with torch.no_grad():
                        after[kind][f"lr={lr:g},steps={n}"].append(float(model.loss(fitted, query)))
    none = float(np.mean(before))
    return {kind: {"none": none, **{key: float(np.mean(v)) for key, v in fits.items()}} for kind, fits in after.items()}


def ceiling(env_name: str, family: str, prior_path: Path, plain_path: Path, n_tasks: int = 12,
            steps: int = 300, seed: int = 0, precision: str = "fp32", blocks: int = 4,
            save_rollouts: Path | None = None) -> dict:
    """Task-fit losses of the plain model and the prior on held-out rollouts, and their ratios to
    the plain model's unfitted loss on the same query blocks."""
    from mole_cli.diagnostics.adaptation import held_out_rollouts
    from mole_cli.io.checkpoint import load_model, training_settings

    m = training_settings(load_model(prior_path)[2])["m"]
    if steps // m < blocks + 1:  # before the rollouts, which take minutes
        raise MoleError(f"--steps {steps} holds fewer than {blocks + 1} blocks of the prior's M = {m}; "
                        f"raise --steps or lower --blocks")
    buf, returns, (prior, model), (plain, plain_model), trained = held_out_rollouts(
        env_name, family, prior_path, plain_path, n_tasks, steps, seed, precision)
    out: dict = dict(env=env_name, family=family, tasks=n_tasks, steps=steps, blocks=blocks, m=trained["m"],
                     mean_rollout_return=float(np.mean(returns)))
    if save_rollouts is not None:
        buf.save(save_rollouts)
    for name, (mdl, p) in {"plain": (plain_model, plain), "prior": (model, prior)}.items():
        fits = task_fit(mdl, p, buf, trained["m"], blocks, seed=seed + 1)
        out[name], out[f"{name}_other_task"] = fits["same"], fits["other"]
    base = out["plain"]["none"]
    for name in ("plain", "prior", "plain_other_task", "prior_other_task"):
        fits = {k: v for k, v in out[name].items() if k != "none"}
        best = min(fits, key=fits.get)
        out[f"{name}_best"] = best
        out[f"{name}_best_vs_plain"] = fits[best] / base
    return out


app = typer.Typer(add_completion=False, help=__doc__.split("\n\n")[0])


@app.command()
def main_cmd(env: str = typer.Option(...), family: str = typer.Option(...),
             prior: Path | None = typer.Option(None, help="MAML prior [default: the one shipped for ENV-FAMILY]"),
             plain: Path | None = typer.Option(None, help="plain model [default: the one shipped for ENV-FAMILY]"),
             tasks: int = 12, steps: int = 300, seed: int = 0, blocks: int = 4, precision: str = PRECISION_OPT,
             save_rollouts: Path | None = typer.Option(None, help="also keep the held-out rollouts (Parquet)"),
             json_out: Path | None = typer.Option(None, "--json")) -> None:
    """Task-fit ceiling of the plain model and the prior on held-out tasks."""
    from mole_cli.stages.models import shipped_model

    if tasks < 1 or steps < 1 or blocks < 1:
        raise MoleError(f"--tasks, --steps and --blocks must be positive; got {tasks}, {steps}, {blocks}")
    for path in (save_rollouts, json_out):
        if path is not None and path.exists():
            raise MoleError(f"{path} exists; pass a new file (nothing is overwritten)")
    prior = prior or shipped_model(env, family, "prior")
    plain = plain or shipped_model(env, family, "mbrl")
    row = ceiling(env, family, prior, plain, tasks, steps, seed, resolve_precision(precision), blocks, save_rollouts)
    base = row["plain"]["none"]
    print(f"{env}-{family}: {tasks} held-out tasks x {steps} steps, {blocks} query blocks of {row['m']} each")
    cols = ("plain", "plain_other_task", "prior", "prior_other_task")
    print("query loss / the plain model's unfitted loss on the same blocks (fit on the task's own data, "
          "or on the next task's)")
    print("| fit | " + " | ".join(c.replace("_other_task", ", other task") for c in cols) + " |")
    print("|---|" + "---|" * len(cols))
    for key in row["plain"]:
        print(f"| {key} | " + " | ".join(f"{row[c][key] / base:.3f}" for c in cols) + " |")
    print("best fit / plain unfitted: " + ", ".join(
        f"{c.replace('_other_task', ', other task')} {row[c + '_best_vs_plain']:.3f} ({row[c + '_best']})" for c in cols))
    if json_out is not None:
        json_out.write_text(json.dumps(row, indent=1))


def main() -> None:
    run_cli(lambda: app(standalone_mode=True))


if __name__ == "__main__":
    main()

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


def block_mask(n: int, blocks: int, m: int, generator: torch.Generator) -> torch.Tensor:
    """A mask of ``blocks`` disjoint blocks of ``m`` consecutive transitions among ``n``: the query."""
    if n // m < blocks + 1:
        raise MoleError(f"a rollout of {n} transitions holds fewer than {blocks + 1} blocks of {m}; "
                        f"collect longer rollouts or lower --blocks")
    starts = torch.randperm(n // m, generator=generator)[:blocks] * m
    mask = torch.zeros(n, dtype=torch.bool)
    for s in starts.tolist():
        mask[s:s + m] = True
    return mask


def _select(t: Transitions, mask: torch.Tensor) -> Transitions:
    return Transitions(t.obs[mask], t.action[mask], t.next_obs[mask])


def split_blocks(t: Transitions, blocks: int, m: int, generator: torch.Generator) -> tuple[Transitions, Transitions]:
    """(fit, query): ``blocks`` disjoint blocks of ``m`` consecutive transitions as the query, the rest to fit."""
    mask = block_mask(t.obs.shape[0], blocks, m, generator)
    return _select(t, ~mask), _select(t, mask)


def task_fit(model: DynamicsModel, params: Params, buf: RolloutBuffer, m: int = 16, blocks: int = 4,
             lrs: Sequence[float] = FIT_LRS, steps: Sequence[int] = FIT_STEPS, seed: int = 1,
             again: RolloutBuffer | None = None) -> dict[str, dict[str, float]]:
    """Mean held-out query loss over rollouts, unfitted ("none") and after each (lr, steps) fit:
    ``same`` fits each rollout's own other transitions, ``other`` those of the next rollout (another
    task, same policy): what ``same`` gains beyond ``other`` is what the task itself teaches, the
    rest is the rollouts' state distribution, which any online learner also picks up.

    With ``again`` (rollout i another trajectory under rollout i's task), ``again`` fits that
    rollout's transitions outside the same blocks: the task without the query's own neighbourhood.
    Transitions 0.01 s apart are near copies, so ``same`` also gains from fitting the query's own
    stretch of trajectory; what ``same`` gains beyond ``again`` is that, not the task."""
    gen = torch.Generator().manual_seed(seed)
    rollouts = [r.transitions() for r in buf.rollouts]
    if len(rollouts) < 2:
        raise MoleError(f"the task fit needs at least 2 rollouts (one to fit another task on); got {len(rollouts)}")
    seconds = [r.transitions() for r in again.rollouts] if again is not None else None
    if seconds is not None and [t.obs.shape[0] for t in seconds] != [t.obs.shape[0] for t in rollouts]:
        raise MoleError("the second rollouts must match the first in number and length, one per task")
    masks = [block_mask(t.obs.shape[0], blocks, m, gen) for t in rollouts]
    splits = [(_select(t, ~mask), _select(t, mask)) for t, mask in zip(rollouts, masks)]
    kinds = ("same", "other") + (("again",) if seconds is not None else ())
    keys = [f"lr={lr:g},steps={n}" for lr in lrs for n in sorted(steps)]
    before: list[float] = []
    after: dict[str, dict[str, list[float]]] = {kind: {key: [] for key in keys} for kind in kinds}
    for i, (fit, query) in enumerate(splits):
        with torch.no_grad():
            before.append(float(model.loss(params, query)))
        data = {"same": fit, "other": splits[(i + 1) % len(splits)][0]}
        if seconds is not None:
            data["again"] = _select(seconds[i], ~masks[i])
        for kind in kinds:
            for lr in lrs:
                for n, fitted in fine_tune(model, params, data[kind], lr, sorted(steps)):
                    with torch.no_grad():
                        after[kind][f"lr={lr:g},steps={n}"].append(float(model.loss(fitted, query)))
    none = float(np.mean(before))
    return {kind: {"none": none, **{key: float(np.mean(v)) for key, v in fits.items()}} for kind, fits in after.items()}


def ceiling(env_name: str, family: str, prior_path: Path, plain_path: Path, n_tasks: int = 12,
            steps: int = 300, seed: int = 0, precision: str = "fp32", blocks: int = 4,
            save_rollouts: Path | None = None, again: bool = False) -> dict:
    """Task-fit losses of the plain model and the prior on held-out rollouts, and their ratios to
    the plain model's unfitted loss on the same query blocks; with ``again`` also the fit on a
    second rollout of each task."""
    from mole_cli.diagnostics.adaptation import held_out_rollouts
    from mole_cli.io.checkpoint import load_model, training_settings

    m = training_settings(load_model(prior_path)[2])["m"]
    if steps // m < blocks + 1:  # before the rollouts, which take minutes
        raise MoleError(f"--steps {steps} holds fewer than {blocks + 1} blocks of the prior's M = {m}; "
                        f"raise --steps or lower --blocks")
    held = held_out_rollouts(env_name, family, prior_path, plain_path, n_tasks, steps, seed, precision, again=again)
    out: dict = dict(env=env_name, family=family, tasks=n_tasks, steps=steps, blocks=blocks, m=held.trained["m"],
                     mean_rollout_return=float(np.mean(held.returns)))
    if save_rollouts is not None:
        held.buf.save(save_rollouts)
        if held.again is not None:
            held.again.save(again_path(save_rollouts))
    for name, (p, mdl) in {"plain": held.plain, "prior": held.prior}.items():
        for kind, fit in task_fit(mdl, p, held.buf, held.trained["m"], blocks, seed=seed + 1, again=held.again).items():
            out[name + SUFFIX[kind]] = fit
    base = out["plain"]["none"]
    for name in columns(again):
        fits = {k: v for k, v in out[name].items() if k != "none"}
        best = min(fits, key=fits.get)
        out[f"{name}_best"] = best
        out[f"{name}_best_vs_plain"] = fits[best] / base
    return out


#: The result's column suffix of each fit of ``task_fit``, and how the table names it.
SUFFIX = {"same": "", "other": "_other_task", "again": "_same_task_again"}
LABEL = {"same": "", "other": ", other task", "again": ", same task again"}


def columns(again: bool) -> list[str]:
    """The result's columns: each model's own-rollout fit, then its controls."""
    return [name + SUFFIX[kind] for name in ("plain", "prior") for kind in SUFFIX if again or kind != "again"]


def label(column: str) -> str:
    """A column's name in the printed table, e.g. "plain, other task"."""
    name, _, rest = column.partition("_")
    kind = next(k for k, suffix in SUFFIX.items() if suffix == (f"_{rest}" if rest else ""))
    return name + LABEL[kind]


def again_path(path: Path) -> Path:
    """Where ``--save-rollouts`` keeps the second rollouts: beside the first, ``-again`` in the name."""
    return path.with_name(f"{path.stem}-again{path.suffix}")


app = typer.Typer(add_completion=False, help=__doc__.split("\n\n")[0])


@app.command()
def main_cmd(env: str = typer.Option(...), family: str = typer.Option(...),
             prior: Path | None = typer.Option(None, help="MAML prior [default: the one shipped for ENV-FAMILY]"),
             plain: Path | None = typer.Option(None, help="plain model [default: the one shipped for ENV-FAMILY]"),
             tasks: int = 12, steps: int = 300, seed: int = 0, blocks: int = 4, precision: str = PRECISION_OPT,
             again: bool = typer.Option(False, "--again", help="also fit a second rollout of each task "
                                        "(the task without the query's own stretch of trajectory; twice the rollouts)"),
             save_rollouts: Path | None = typer.Option(None, help="also keep the held-out rollouts (Parquet)"),
             json_out: Path | None = typer.Option(None, "--json")) -> None:
    """Task-fit ceiling of the plain model and the prior on held-out tasks."""
    from mole_cli.stages.models import shipped_model

    if tasks < 1 or steps < 1 or blocks < 1:
        raise MoleError(f"--tasks, --steps and --blocks must be positive; got {tasks}, {steps}, {blocks}")
    keep = [save_rollouts, json_out] + ([again_path(save_rollouts)] if again and save_rollouts else [])
    for path in keep:
        if path is not None and path.exists():
            raise MoleError(f"{path} exists; pass a new file (nothing is overwritten)")
    prior = prior or shipped_model(env, family, "prior")
    plain = plain or shipped_model(env, family, "mbrl")
    row = ceiling(env, family, prior, plain, tasks, steps, seed, resolve_precision(precision), blocks,
                  save_rollouts, again)
    base = row["plain"]["none"]
    print(f"{env}-{family}: {tasks} held-out tasks x {steps} steps, {blocks} query blocks of {row['m']} each")
    cols = columns(again)
    print("query loss / the plain model's unfitted loss on the same blocks (fit on the task's own data, "
          "on the next task's" + (", or on a second rollout of the same task)" if again else ")"))
    print("| fit | " + " | ".join(label(c) for c in cols) + " |")
    print("|---|" + "---|" * len(cols))
    for key in row["plain"]:
        print(f"| {key} | " + " | ".join(f"{row[c][key] / base:.3f}" for c in cols) + " |")
    print("best fit / plain unfitted: " + ", ".join(
        f"{label(c)} {row[c + '_best_vs_plain']:.3f} ({row[c + '_best']})" for c in cols))
    if json_out is not None:
        json_out.write_text(json.dumps(row, indent=1))


def main() -> None:
    run_cli(lambda: app(standalone_mode=True))


if __name__ == "__main__":
    main()

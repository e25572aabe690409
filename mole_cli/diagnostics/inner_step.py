"""Inner-step ablation: MAML priors meta-trained on the same data with different inner steps.

From a meta-train run's saved rollouts (``data/train-iterNN.parquet`` and ``val-iterNN``), a
quarter of the training rollouts (whole rollouts, so whole tasks) is held out with the run's
validation rollouts; each setting then meta-trains a prior from the same initial weights with
the same window draws and reports, on the held-out windows, the query loss before and after one
step of its own inner step size, and the plain model's after one step of 0.01.

Settings: a number (a fixed η), ``learned:η`` (one step size per parameter tensor, from η) or
``units:η`` (one per unit: a vector per bias, η_jk = a_j b_k per weight; factored Meta-SGD),
optionally followed by ``:clipC`` (the inner gradient clipped to norm C in meta-training), by
``:apart`` (meta-trained with each window's support drawn apart from its query in the same
rollout) and by ``@K`` or ``@K/M`` for other support/query windows than the run's (the held-out
windows then hold that many transitions too). Every prior is measured on held-out windows of both
placements: the support just before the query (what k-shot adapts from; the main columns) and
apart from it (``apart_`` columns: what the step learns of the task rather than of the query's
own stretch of trajectory). ``--max-grad-norm`` clips the evaluated steps (the prior's and
the plain model's) as the online methods' ``--max-grad-norm`` does; ``--prior-init plain``
starts each prior from the plain model's weights, as ``mole meta-train --prior-init plain``.
``--rollouts`` adds the same measurement on windows of other rollouts (``held_*`` columns), e.g.
the on-policy held-out rollouts that ``diagnostics.ceiling --save-rollouts`` keeps.

    python -m mole_cli.diagnostics.inner_step runs/priors-full/cheetah-slopes --iterations 4 \\
        --settings 0.01,0.1,learned:0.1,0.01:clip3 --epochs 10
"""

from __future__ import annotations

import functools
import json
import time
from pathlib import Path

import torch
import typer

from mole_cli.config import PRIOR_INITS
from mole_cli.diagnostics import emit_table, run_cli
from mole_cli.errors import MoleError, unknown_choice
from tasks.base import PAPER_HEIGHTS


def _parse(setting: str) -> tuple[float, str | None, float | None, int | None, int | None, str]:
    """(η, learned shape (None: fixed), inner clip or None, K or None, M or None, support placement)."""
    text, _, window = setting.partition("@")
    parts = text.split(":")
    learned = {"learned": "tensor", "units": "units"}.get(parts[0])
    step, options = (parts[1] if len(parts) > 1 else "", parts[2:]) if learned else (parts[0], parts[1:])
    try:
        value = float(step)
    except ValueError:
        raise MoleError(f"bad inner-step setting {setting!r}; use a number, learned:NUMBER or units:NUMBER, "
                        f"then optionally :clipC and :apart") from None
    if not value > 0:
        raise MoleError(f"inner step must be > 0, got {setting!r}")
    clip, support = None, "before"
    for option in options:
        if option == "apart":
            support = "apart"
        elif option.startswith("clip"):
            try:
                clip = float(option[len("clip"):])
            except ValueError:
                raise MoleError(f"bad inner clip {option!r}; use :clipNUMBER, e.g. 0.01:clip3") from None
            if not clip > 0:
                raise MoleError(f"inner clip must be > 0, got {option!r}")
        else:
            raise MoleError(f"unknown option {option!r} in setting {setting!r}; valid choices: clipNUMBER, apart")
    k = m = None
    if window:
        try:
            k, _, rest = window.partition("/")
            k = int(k)
            m = int(rest) if rest else k
        except ValueError:
            raise MoleError(f"bad window {window!r}; use @K or @K/M") from None
    return value, learned, clip, k, m, support


def ablation(run: Path, iterations: int, settings: list[str], epochs: int, seed: int = 0,
             n_windows: int = 512, max_grad_norm: float = 0.0, prior_init: str = "random",
             rollouts: Path | None = None) -> list[dict]:
    import tasks
    from mole_cli.io.rollouts import RolloutBuffer
    from mole_cli.learning.fit import train_supervised
    from mole_cli.learning.maml import adapted_loss, steps_per_epoch, train_prior
    from mole_cli.learning.model import DynamicsModel, Normaliser, init_params
    from mole_cli.online.methods import PLAIN_ONLINE_LR
    from mole_cli.stages.models import model_config_for

    if prior_init not in PRIOR_INITS:
        raise unknown_choice("prior init", prior_init, PRIOR_INITS)
    parsed = [_parse(s) for s in settings]  # every setting checked before any training
    if not (run / "state.json").is_file():
        raise MoleError(f"{run} is not a meta-train output directory (no state.json)")
    if rollouts is not None and not rollouts.is_file():
        raise MoleError(f"--rollouts {rollouts} is not a file; give a rollouts Parquet file")
    state = json.loads((run / "state.json").read_text())
    cfg = state["config"]
    if iterations > state["completed_iterations"]:
        raise MoleError(f"{run} has {state['completed_iterations']} finished iterations, asked for {iterations}")
    env = tasks.ENVS[cfg["env"]].make(cfg["family"], control_dt=cfg.get("control_dt"), heights=cfg.get("heights", PAPER_HEIGHTS))
    pool = RolloutBuffer(env.observation_space.shape[0], env.action_space.shape[0])
    held = RolloutBuffer(env.observation_space.shape[0], env.action_space.shape[0])
    for it in range(iterations):
        pool.extend(RolloutBuffer.load(run / "data" / f"train-iter{it:02d}.parquet"))
        held.extend(RolloutBuffer.load(run / "data" / f"val-iter{it:02d}.parquet"))
    train, extra = pool.split(0.25, torch.Generator().manual_seed(seed))
    held.extend(extra)
    mcfg = model_config_for(env, tuple(cfg["hidden"]))
    model = DynamicsModel(mcfg, Normaliser.fit(train.all_transitions(), mcfg))
    init = init_params(mcfg, torch.Generator().manual_seed(seed))
    plain = train_supervised(model, init, train.all_transitions(), epochs, cfg["batch_size"],
                             torch.Generator().manual_seed(seed + 2)).params
    start = plain if prior_init == "plain" else init
    other = RolloutBuffer.load(rollouts) if rollouts is not None else None

    plain_losses: dict[tuple, tuple[float, float]] = {}  # the same windows for every setting of a K, M

    def measure(prior: dict, lr, windows, k: int, m: int, prefix: str = "") -> dict:
        if (k, m, prefix) not in plain_losses:
            plain_losses[k, m, prefix] = adapted_loss(model, plain, windows, k, m, PLAIN_ONLINE_LR,
                                                      max_norm=max_grad_norm)
        plain_pre, plain_post = plain_losses[k, m, prefix]
        pre, post = adapted_loss(model, prior, windows, k, m, lr, max_norm=max_grad_norm)
        return {f"{prefix}{key}": value for key, value in dict(
            pre=pre, post=post, step_ratio=post / pre, vs_plain=post / plain_post, plain_pre=plain_pre,
            plain_post=plain_post).items()}

    rows = []
    for setting, (eta, learned, clip, k, m, support) in zip(settings, parsed):
        k, m = k or cfg["k"], m or cfg["m"]
        windows = held.sample_windows(n_windows, k, m, torch.Generator().manual_seed(seed + 1))
        apart = held.sample_windows(n_windows, k, m, torch.Generator().manual_seed(seed + 1), support="apart")
        n_steps = steps_per_epoch(len(train), cfg["meta_batch"], k, m)
        t0 = time.perf_counter()
        sampler = functools.partial(train.sample_windows, support=support)
        result = train_prior(model, start, sampler, epochs, n_steps, torch.Generator().manual_seed(seed + 3),
                             k=k, m=m, meta_batch=cfg["meta_batch"], inner_lr=eta, outer_lr=cfg["outer_lr"],
                             learn_inner_lr=learned is not None, learned_shape=learned or "tensor",
                             inner_max_norm=clip)
        seconds = time.perf_counter() - t0
        lr = result.inner_lr or eta
        row = dict(setting=setting, prior_init=prior_init, inner_clip=clip or 0.0, eval_clip=max_grad_norm,
                   support=support, k=k, m=m, meta_steps=epochs * n_steps, train_rollouts=train.n_rollouts,
                   held_out_rollouts=held.n_rollouts, **measure(result.params, lr, windows, k, m),
                   **measure(result.params, lr, apart, k, m, "apart_"))
        if other is not None:
            held_windows = other.sample_windows(n_windows, k, m, torch.Generator().manual_seed(seed + 1))
            row |= measure(result.params, lr, held_windows, k, m, "held_")
        steps = json.dumps(_step_summary(result.inner_lr)) if result.inner_lr else ""
        rows.append(row | dict(learned_steps=steps, seconds=seconds))
    return rows


def _step_summary(steps: dict) -> dict:
    """Each tensor's learned step: the number, or (per unit) its elements' [min, median, max]."""
    from mole_cli.learning.functional import IN_UNITS, OUT_UNITS, step_for

    out = {}
    for name in dict.fromkeys(n.removesuffix(OUT_UNITS).removesuffix(IN_UNITS) for n in steps):
        value = step_for(steps, name)
        if isinstance(value, torch.Tensor) and value.dim():
            out[name] = [round(float(q), 5) for q in torch.quantile(value.flatten().double(),
                                                                     torch.tensor([0.0, 0.5, 1.0], dtype=torch.double))]
        else:
            out[name] = round(float(value), 4)
    return out


def main(run: Path = typer.Argument(..., help="A meta-train output directory."),
         iterations: int = typer.Option(4, help="Use the data of the first N iterations."),
         settings: str = typer.Option("0.01,0.1,learned:0.1", help="Comma-separated: a number, learned:NUMBER or units:NUMBER, then optionally :clipC, :apart and @K or @K/M."),
         epochs: int = typer.Option(10), seed: int = typer.Option(0),
         max_grad_norm: float = typer.Option(0.0, help="clip the evaluated steps' gradient norm (0: not)"),
         prior_init: str = typer.Option("random", help=f"each prior's start: {' or '.join(PRIOR_INITS)}"),
         rollouts: Path | None = typer.Option(None, help="also measure on windows of these rollouts (Parquet)"),
         json_out: Path | None = typer.Option(None, "--json")) -> None:
    rows = ablation(run, iterations, [s.strip() for s in settings.split(",") if s.strip()], epochs, seed,
                    max_grad_norm=max_grad_norm, prior_init=prior_init, rollouts=rollouts)
    emit_table(rows, json_out)


def cli() -> None:
    run_cli(lambda: typer.run(main))


if __name__ == "__main__":
    cli()

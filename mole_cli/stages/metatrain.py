"""`mole meta-train`: MAML inside the model-based RL loop, plus a plain model on the same data.

Paper Sec. 6 (5) and appendix Table "train-time": iteration 0 collects with random actions; each
later iteration collects on-policy rollouts with MPC and k-shot adaptation of the current prior
under freshly sampled training tasks; all data is aggregated; the normaliser is refitted on all
of it; the MAML prior θ* and the plain MBRL model are trained (warm-started) for E epochs.

Output directory:
  prior.safetensors, mbrl.safetensors        the latest finished iteration's models
  checkpoints/iterNN-{prior,mbrl}.safetensors every iteration (the appendix's data-amount study)
  data/{train,val}-iterNN.parquet             the rollouts each iteration collected
  training_log.parquet                        one row per iteration x epoch x model
  state.json                                  config, command, finished iterations (written last)

Checkpoint selection: after every iteration each iteration's prior so far is scored by its
held-out loss one adapt step after (K support, M query) on the newest iteration's validation
windows (the same windows for all, drawn from every validation rollout so far, so the on-policy
data the trials resemble weighs in); ``prior.safetensors`` is the best one, its iteration recorded
in the file (``selected_iteration``), in the log (rows with ``epoch = SELECTION_EPOCH``) and in
state.json. Ties go to the later iteration. ``mbrl.safetensors`` is always the latest plain model.
A killed run resumes from its last finished iteration: every file is written atomically and
state.json only after the iteration's files.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import torch

from mole_cli.config import MetaTrainConfig
from mole_cli.errors import MoleError
from mole_cli.io.checkpoint import (
    LEARNED_STEP_KEY,
    load_model,
    save_model,
    training_settings,
    user_metadata,
)
from mole_cli.io.outdir import check_run_folder
from mole_cli.io.rollouts import RolloutBuffer
from mole_cli.learning.fit import EpochLog, train_supervised
from mole_cli.learning.maml import adapted_loss, steps_per_epoch, train_prior
from mole_cli.learning.model import DynamicsModel, Normaliser, init_params
from mole_cli.online.methods import PLAIN_ONLINE_LR
from mole_cli.planning.gait import check_planner_family
from mole_cli.progress import progress, stderr_console
from mole_cli.runtime import (
    atomic_write_bytes,
    atomic_write_json,
    check_writable_dir,
    configure_cpu,
    derive_seeds,
)
from mole_cli.stages.models import model_config_for
from mole_cli.stages.rollouts import AgentPolicy, collect
from tasks.base import check_score

#: Validation windows drawn per evaluation (fixed seed per iteration, so numbers are comparable).
N_VAL_WINDOWS = 256
#: Log rows holding each checkpoint's post-adaptation loss on the newest validation windows.
SELECTION_EPOCH = -2
LOG_COLUMNS = ("iteration", "epoch", "model", "train_loss", "val_pre", "val_post", "data_size", "seconds")


def _load_state(out: Path, cfg: MetaTrainConfig) -> int:
    state_path = out / "state.json"
    if not state_path.exists():
        return 0
    try:
        state = json.loads(state_path.read_text())
        done, saved = int(state["completed_iterations"]), state["config"]
    except (ValueError, KeyError, TypeError):
        raise MoleError(f"{state_path} is not a mole meta-train state file; use another --out") from None
    wanted = json.loads(cfg.to_json())
    # Settings added after a run started default to what that run used: it stays resumable.
    defaults = json.loads(MetaTrainConfig(env=cfg.env, family=cfg.family, preset=cfg.preset).to_json())
    saved = {**{k: v for k, v in defaults.items() if k not in saved}, **saved}
    diff = sorted(k for k in set(saved) | set(wanted) if saved.get(k) != wanted.get(k))
    # More iterations continue the same run: no earlier iteration depends on the total.
    if diff and not (diff == ["iterations"] and cfg.iterations >= done):
        raise MoleError(f"{out} holds a meta-train run with a different config (differs in: "
                        f"{', '.join(diff)}); use another --out")
    return done


def _collect_iteration(env, cfg: MetaTrainConfig, it: int, model: DynamicsModel | None, prior,
                       step_sizes) -> tuple:
    """This iteration's training and validation rollouts (random at 0, then MPC + k-shot)."""
    from mole_cli.planning.agent import make_agent

    steps = max(cfg.k + cfg.m, cfg.steps_per_iteration // cfg.tasks_per_iteration)
    n_train = cfg.tasks_per_iteration
    if it == 0 and cfg.random_steps is not None:  # random data costs only simulation: more of it, same rollout length
        n_train = max(1, -(-cfg.random_steps // steps))
    n_val = max(1, round(n_train * cfg.val_fraction))
    make_policy = None
    if it > 0:
        policy_seeds = iter(derive_seeds(cfg.seed, 10_000, stream=3000 + it))

        def make_policy():
            agent = make_agent(model, prior, "kshot", env.action_space.low, env.action_space.high,
                               seed=next(policy_seeds), k=cfg.k, lr=step_sizes,
                               planner=cfg.planner_settings(), device=cfg.device, family=env.action_family())
            return AgentPolicy(agent, cfg.score), agent.observe

    what = "random" if it == 0 else "MPC+k-shot"
    train, returns = collect(env, n_train, steps, cfg.seed, stream=2 * it, make_policy=make_policy,
                             iteration=it, label=f"iter {it}: collect ({what})")
    val, _ = collect(env, n_val, steps, cfg.seed, stream=2 * it + 1, make_policy=make_policy,
                     iteration=it, label=f"iter {it}: collect validation")
    return train, val, returns


class _TensorBoard:
    """Optional TensorBoard scalars of a meta-train run: every epoch's losses of both models, and
    per iteration the adaptation ratios and the on-policy return (``--tensorboard DIR``)."""

    def __init__(self, logdir: Path | None, epochs: int) -> None:
        self._writer, self._epochs = None, epochs
        if logdir is None:
            return
        try:
            from torch.utils.tensorboard import SummaryWriter
        except ImportError:
            raise MoleError("--tensorboard needs TensorBoard: pip install 'mole[tensorboard]'") from None
        self._writer = SummaryWriter(log_dir=str(logdir))

    def iteration(self, it: int, rows: list[dict], returns: list[float]) -> None:
        if self._writer is None:
            return
        w = self._writer
        for r in rows:
            if r["epoch"] >= 0:
                step = it * self._epochs + r["epoch"]
                for key in ("train_loss", "val_pre", "val_post"):
                    if np.isfinite(r[key]):
                        w.add_scalar(f"{r['model']}/{key}", r[key], step)
        ev = {r["model"]: r for r in rows if r["epoch"] == -1}
        w.add_scalar("adaptation/prior_post_over_pre", ev["prior"]["val_post"] / ev["prior"]["val_pre"], it)
        w.add_scalar("adaptation/prior_over_plain", ev["prior"]["val_post"] / ev["mbrl"]["val_post"], it)
        w.add_scalar("collect/mean_return", float(np.mean(returns)), it)
        w.add_scalar("data/transitions", ev["prior"]["data_size"], it)
        w.flush()

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()


def meta_train(cfg: MetaTrainConfig, out: Path, tensorboard: Path | None = None) -> Path:
    """Run (or resume) the loop; returns ``out``. ``tensorboard``: also log scalars there."""
    import tasks

    configure_cpu()
    check_planner_family(cfg.planner, tasks.ENVS[cfg.env].make(cfg.family, train_set=cfg.train_set).action_family())
    check_run_folder(out, "meta-train")
    check_writable_dir(out)
    check_score(cfg.score)
    if cfg.control_dt is None:  # the task's rate, recorded so that a model is never used at another
        cfg = dataclasses.replace(cfg, control_dt=float(tasks.ENVS[cfg.env].env_class.CONTROL_DT))
    done = _load_state(out, cfg)
    if done >= cfg.iterations:
        stderr_console().print(f"meta-train in {out} already finished ({done} iterations)")
        return out
    env = tasks.ENVS[cfg.env].make(cfg.family, train_set=cfg.train_set, heights=cfg.heights, control_dt=cfg.control_dt)
    mcfg = model_config_for(env, cfg.hidden)
    train_buf = RolloutBuffer(mcfg.obs_dim, mcfg.action_dim)
    val_buf = RolloutBuffer(mcfg.obs_dim, mcfg.action_dim)
    for it in range(done):  # resume: reload the data of finished iterations
        train_buf.extend(RolloutBuffer.load(out / "data" / f"train-iter{it:02d}.parquet"))
        val_buf.extend(RolloutBuffer.load(out / "data" / f"val-iter{it:02d}.parquet"))
    log_rows = _read_log(out) if done else []
    log_rows = [r for r in log_rows if r["iteration"] < done]
    if done:
        prior, model, last_meta = load_model(out / "checkpoints" / f"iter{done - 1:02d}-prior.safetensors",
                                             expect_env=cfg.env, expect_family=cfg.family)
        step_sizes = training_settings(last_meta)["inner_lr"]
        plain, _, _ = load_model(out / "checkpoints" / f"iter{done - 1:02d}-mbrl.safetensors",
                                 expect_env=cfg.env, expect_family=cfg.family)
        stderr_console().print(f"resuming meta-train in {out} at iteration {done}")
    else:
        gen = torch.Generator().manual_seed(derive_seeds(cfg.seed, 1, stream=999)[0])
        prior = init_params(mcfg, gen, cfg.device)
        plain = {k: v.clone() for k, v in prior.items()}
        model = None
        step_sizes = cfg.inner_lr  # a learned step starts from η and is carried over iterations
    command = " ".join(shlex.quote(a) for a in ["mole", *sys.argv[1:]]) if sys.argv else ""
    prior_epochs = cfg.prior_epochs or cfg.epochs
    board = _TensorBoard(tensorboard, max(cfg.epochs, prior_epochs))
    try:
        for it in range(done, cfg.iterations):
            t0 = time.perf_counter()
            train_new, val_new, returns = _collect_iteration(env, cfg, it, model, prior, step_sizes)
            train_buf.extend(train_new)
            val_buf.extend(val_new)
            # Normalise with statistics of ALL aggregated data (not per iteration; docs/REFERENCE.md).
            model = DynamicsModel(mcfg, Normaliser.fit(train_buf.all_transitions(), mcfg)).to(cfg.device)
            gen = torch.Generator().manual_seed(derive_seeds(cfg.seed, 1, stream=1000 + it)[0])
            val_gen = torch.Generator().manual_seed(derive_seeds(cfg.seed, 1, stream=2000 + it)[0])
            val_tasks = val_buf.sample_windows(N_VAL_WINDOWS, cfg.k, cfg.m, val_gen).to(cfg.device)
            n_steps = steps_per_epoch(len(train_buf), cfg.meta_batch, cfg.k, cfg.m)
            rows: list[dict] = []
            plain_epoch = cfg.epochs

            def record(kind: str, log: EpochLog, pre: float, post: float) -> None:
                rows.append(dict(iteration=it, epoch=log.epoch, model=kind, train_loss=log.train_loss,
                                 val_pre=pre, val_post=post, data_size=len(train_buf),
                                 seconds=time.perf_counter() - t0))

            with progress() as bar:
                def fit_prior(start: dict) -> None:
                    nonlocal prior, step_sizes
                    task = bar.add_task(f"iter {it}: MAML prior", total=prior_epochs)

                    def on_prior_epoch(log: EpochLog) -> None:
                        record("prior", log, float("nan") if log.val_pre is None else log.val_pre,
                               float("nan") if log.val_loss is None else log.val_loss)
                        bar.advance(task)

                    result = train_prior(model, start, train_buf.sample_windows, prior_epochs, n_steps, gen, k=cfg.k,
                                         m=cfg.m, meta_batch=cfg.meta_batch, inner_lr=step_sizes,
                                         outer_lr=cfg.outer_lr, first_order=cfg.first_order, val_tasks=val_tasks,
                                         callback=on_prior_epoch, learn_inner_lr=cfg.inner_step == "learned",
                                         inner_max_norm=cfg.inner_max_grad_norm)
                    prior = result.params
                    step_sizes = result.inner_lr or step_sizes

                def fit_plain() -> None:
                    nonlocal plain, plain_epoch
                    task2 = bar.add_task(f"iter {it}: plain model", total=cfg.epochs)
                    val_flat = val_buf.all_transitions()

                    def on_plain_epoch(log: EpochLog) -> None:
                        record("mbrl", log, float("nan") if log.val_loss is None else log.val_loss, float("nan"))
                        bar.advance(task2)

                    fitted = train_supervised(model, plain, train_buf.all_transitions(), cfg.epochs, cfg.batch_size,
                                              gen, lr=cfg.outer_lr, val=val_flat, callback=on_plain_epoch,
                                              select=cfg.plain_epochs)
                    plain = fitted.params
                    plain_epoch = cfg.epochs if fitted.selected_epoch is None else fitted.selected_epoch

                if it == 0 and cfg.prior_init == "plain":
                    # Meta-learning starts from a model that already predicts: the plain model's weights.
                    fit_plain()
                    fit_prior(plain)
                else:
                    fit_prior(prior)
                    fit_plain()
            # Validation on fixed windows: pre/post one adapt step, both models (the adaptation measure).
            # The plain model is adapted with the step its online method uses (it was not trained for one).
            for kind, params, lr in (("prior", prior, step_sizes), ("mbrl", plain, PLAIN_ONLINE_LR)):
                pre, post = adapted_loss(model, params, val_tasks, cfg.k, cfg.m, lr, max_norm=cfg.inner_max_grad_norm)
                rows.append(dict(iteration=it, epoch=-1, model=kind, train_loss=float("nan"), val_pre=pre,
                                 val_post=post, data_size=len(train_buf), seconds=time.perf_counter() - t0))
            _save_iteration(out, cfg, it, model, prior, plain, train_new, val_new, command, returns, step_sizes,
                            plain_epoch)
            log_rows = [r for r in log_rows if r["epoch"] != SELECTION_EPOCH] + rows
            log_rows += _selection_rows(out, cfg, it, val_tasks, len(train_buf), time.perf_counter() - t0)
            selected = select_iteration(log_rows)
            _ship_selected(out, selected)
            _write_log(out, log_rows)
            atomic_write_json(out / "state.json", {"config": json.loads(cfg.to_json()), "completed_iterations": it + 1,
                                                   "command": command, "selected_iteration": selected})
            board.iteration(it, rows, returns)
            ev = {r["model"]: r for r in rows if r["epoch"] == -1}
            stderr_console().print(
                f"iter {it}: data {len(train_buf)}  mean return {np.mean(returns):.1f}  "
                f"prior val {ev['prior']['val_pre']:.4f} -> {ev['prior']['val_post']:.4f} adapted  "
                f"plain val {ev['mbrl']['val_pre']:.4f} -> {ev['mbrl']['val_post']:.4f} adapted (epoch {plain_epoch})  "
                f"selected prior: iter {selected}  ({time.perf_counter() - t0:.0f} s)")
    finally:
        board.close()
    return out


def select_iteration(log_rows: list[dict]) -> int:
    """The iteration whose prior has the lowest post-adaptation loss in the selection rows
    (``epoch == SELECTION_EPOCH``); ties and non-finite losses favour later iterations."""
    rows = [r for r in log_rows if r["epoch"] == SELECTION_EPOCH and r["model"] == "prior"]
    finite = [r for r in rows if math.isfinite(r["val_post"])]
    if not finite:
        if not rows:
            raise MoleError("the training log holds no checkpoint-selection rows")
        return max(r["iteration"] for r in rows)
    return min(finite, key=lambda r: (r["val_post"], -r["iteration"]))["iteration"]


def _selection_rows(out: Path, cfg: MetaTrainConfig, it: int, val_tasks, data_size: int, seconds: float) -> list[dict]:
    """Every finished iteration's prior scored on this iteration's validation windows (a kept run
    whose older checkpoints were left out scores those it has)."""
    rows = []
    for j in range(it + 1):
        path = out / "checkpoints" / f"iter{j:02d}-prior.safetensors"
        if j < it and not path.exists():
            continue
        params, model, meta = load_model(path, device=cfg.device)
        pre, post = adapted_loss(model, params, val_tasks, cfg.k, cfg.m, training_settings(meta)["inner_lr"],
                                 max_norm=cfg.inner_max_grad_norm)
        rows.append(dict(iteration=j, epoch=SELECTION_EPOCH, model="prior", train_loss=float("nan"),
                         val_pre=pre, val_post=post, data_size=data_size, seconds=seconds))
    return rows


def _ship_selected(out: Path, iteration: int) -> None:
    """``prior.safetensors`` := the selected iteration's prior, its metadata saying so."""
    params, model, meta = load_model(out / "checkpoints" / f"iter{iteration:02d}-prior.safetensors")
    meta = user_metadata(meta) | {"selected_iteration": str(iteration)}
    save_model(out / "prior.safetensors", params, model, meta)


def _save_iteration(out: Path, cfg: MetaTrainConfig, it: int, model: DynamicsModel, prior, plain,
                    train_new: RolloutBuffer, val_new: RolloutBuffer, command: str, returns,
                    step_sizes, plain_epoch: int) -> None:
    train_new.save(out / "data" / f"train-iter{it:02d}.parquet")
    val_new.save(out / "data" / f"val-iter{it:02d}.parquet")
    for kind, params in (("prior", prior), ("mbrl", plain)):
        meta = {"env": cfg.env, "family": cfg.family, "kind": kind, "iteration": str(it),
                "iterations": str(cfg.iterations), "training_config": cfg.to_json(), "command": command,
                "mean_collect_return": f"{float(np.mean(returns)):.6g}"}
        if kind == "prior" and isinstance(step_sizes, dict):
            meta[LEARNED_STEP_KEY] = json.dumps(step_sizes, sort_keys=True)
        if kind == "mbrl":
            meta["selected_epoch"] = str(plain_epoch)  # of this iteration's epochs (0: none improved)
        save_model(out / "checkpoints" / f"iter{it:02d}-{kind}.safetensors", params, model, meta)
        save_model(out / f"{kind}.safetensors", params, model, meta)


def _write_log(out: Path, rows: list[dict]) -> None:
    table = pa.table({c: [r[c] for r in rows] for c in LOG_COLUMNS})
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    atomic_write_bytes(out / "training_log.parquet", sink.getvalue().to_pybytes())


def _read_log(out: Path) -> list[dict]:
    path = out / "training_log.parquet"
    if not path.exists():
        return []
    try:
        return pq.read_table(path).to_pylist()
    except (pa.ArrowException, OSError, ValueError) as exc:
        msg = " ".join(str(exc).split())[:200]
        raise MoleError(f"training log {path} is not a readable Parquet file (truncated or corrupted?): "
                        f"{msg}; restore it or use another --out") from None

"""Prequential (test-then-train) evaluation of an online method on a stream, as a trial's artefacts.

At example t the method's current parameters predict y_t, the error is recorded, and only then
does the method learn from the window ending at t (newest K examples; the K before them feed
MOLe's new-task proposal). The artefacts are a trial's (run.mcap, steps.parquet, summary.json),
with the stream read into the trial's fields: ``obs`` = the features, ``action`` empty,
``reward`` = −(squared error), ``x`` = the target, ``predicted_return`` = the prediction,
``pred_mse`` = the squared error. So ``mole info``, ``mole plot posteriors`` and the compare
tables read a stream run unchanged.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import torch

from mole_cli.errors import MoleError
from mole_cli.learning.online_optimizer import PAPER_ANCHOR, PAPER_OPTIMIZER
from mole_cli.learning.regression import as_transitions
from mole_cli.stream.table import StreamTable

#: Stream method names -> the online method they run (the plain model's two are named as in trials too).
STREAM_METHODS = {"mole": "mole", "kshot": "kshot", "continued": "continued", "plain": "mbrl",
                  "plain-online": "mbrl-online", "mbrl": "mbrl", "mbrl-online": "mbrl-online"}


def segments_of(tasks: tuple[str, ...] | None, n: int) -> np.ndarray:
    """Index of each example's contiguous regime segment (all 0 without task labels)."""
    if tasks is None:
        return np.zeros(n, dtype=int)
    change = np.r_[0, np.cumsum([tasks[i] != tasks[i - 1] for i in range(1, n)])]
    return change.astype(int)


def run_stream(table: StreamTable, method: str, prior_path: Path, plain_path: Path | None, out: Path, *,
               k: int | None = None, lr: float | None = None, mixture: dict | None = None,
               name: str = "stream", seed: int = 0, max_grad_norm: float | None = None,
               online_optimizer: str = PAPER_OPTIMIZER, online_anchor: float = PAPER_ANCHOR) -> dict:
    """One prequential pass; returns the summary written to ``out/summary.json``. ``online_optimizer``
    and ``online_anchor``: of continued, plain-online and MOLe's M step (``learning.online_optimizer``)."""
    from mole_cli.io.artefacts import RunMeta, RunWriter, StepRecord
    from mole_cli.io.checkpoint import file_digest
    from mole_cli.online.methods import (
        METHOD_MODEL,
        PLAIN_ONLINE_LR,
        MethodConfig,
        make_method,
    )
    from mole_cli.online.mixture import MixtureConfig
    from mole_cli.report.analysis import task_matching
    from mole_cli.stream.train import check_features, load_stream_model

    if method not in STREAM_METHODS:
        raise MoleError(f"unknown method {method!r}; valid choices: {', '.join(STREAM_METHODS)}")
    online = STREAM_METHODS[method]
    kind = METHOD_MODEL[online]
    path = prior_path if kind == "prior" else plain_path
    if path is None:
        raise MoleError(f"method {method} needs the plain model (--plain)")
    params, model, meta = load_stream_model(path, expect="prior" if kind == "prior" else "plain")
    check_features(meta, table.features, name)
    trained = json.loads(meta["training_config"])
    k = k or int(trained["k"])
    step = lr if lr is not None else (float(trained["inner_lr"]) if kind == "prior" else PLAIN_ONLINE_LR)
    mix = {"lr": step, "proposal_lr": step, "max_grad_norm": max_grad_norm, "optimizer": online_optimizer,
           "anchor": online_anchor, **(mixture or {})}
    cfg = MethodConfig(mixture=MixtureConfig(**mix), adapt_lr=step, max_grad_norm=max_grad_norm,
                       optimizer=online_optimizer, anchor=online_anchor)
    learner = make_method(online, model.loss, params, cfg, n_values_per_transition=table.y.shape[1])
    data = as_transitions(table.x, table.y)
    n = len(table)
    seg = segments_of(table.tasks, n)
    names = table.tasks or ("stream",) * n
    config = {"kind": "stream", "method": method, "k": k, "lr": step, "mixture": mixture or {}, "max_grad_norm": max_grad_norm,
              "online_optimizer": online_optimizer, "online_anchor": online_anchor, "model": str(Path(path).resolve()), "features": list(table.features), "target": table.target,
              "seed": seed}
    run = RunMeta(env="stream", family=name, schedule=name, method=method, seed=seed, steps=n,
                  n_segments=int(seg.max()) + 1, config=config, prior_digest=file_digest(path),
                  obs_names=tuple(table.features), action_names=())
    active_seq, err_sum = [], 0.0
    t_start = time.perf_counter()
    with RunWriter(out, run, start_ns=0, dt=1.0) as writer:
        for t in range(n):
            t0 = time.perf_counter()
            with torch.no_grad():
                pred = model.predict(learner.params_for_planning(), data.obs[t:t + 1])[0]
            err = float(((pred - data.next_obs[t]) ** 2).sum())
            err_sum += err
            report = None
            if t + 1 >= k:
                newest = data[t + 1 - k:t + 1]
                older = data[t + 1 - 2 * k:t + 1 - k] if t + 1 >= 2 * k else newest[0:0]
                report = learner.observe(newest, older)
            probs = report.probs.tolist() if report is not None else [1.0]
            active = report.active if report is not None else 0
            active_seq.append(active)
            writer.write(StepRecord(
                t=t, task=names[t], segment=int(seg[t]), obs=table.x[t], action=[], reward=-err,
                x=float(table.y[t, 0]), probs=probs, active=active,
                n_components=report.n_components if report is not None else 1,
                created=bool(report.created) if report is not None else False,
                predicted_return=float(pred[0]), plan_ms=0.0, pred_mse=err,
                step_ms=(time.perf_counter() - t0) * 1e3, events=report.events if report is not None else ()))
        wall = time.perf_counter() - t_start
        extra = {"rmse": float(np.sqrt(err_sum / n)), "examples_per_s": n / wall if wall > 0 else float("nan"),
                 "matching_accuracy": float(task_matching(list(names), active_seq)[0]) if table.tasks else None,
                 "config": json.dumps(config, sort_keys=True)}
        return writer.finish(extra)

"""Meta-training a stream prior (MAML, the RL path's ``train_prior``) and a plain model from a table.

Tasks are the table's task column; a meta-training window is K + M consecutive examples of one
task. Checkpoint selection as in the RL loop: training runs in rounds, after each the prior's
held-out post-adaptation loss (windows of held-out tasks) is measured, and the best round ships.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from mole_cli.errors import MoleError
from mole_cli.learning.functional import Params, adam
from mole_cli.learning.maml import adapted_loss, train_prior
from mole_cli.learning.regression import (
    Regressor,
    RegressorConfig,
    as_transitions,
    init_regressor,
)
from mole_cli.learning.transitions import Transitions
from mole_cli.stream.table import StreamTable


@dataclass(frozen=True)
class StreamTrainConfig:
    k: int = 16  # support window (paper: 16)
    m: int = 16  # query window
    inner_lr: float = 0.1  # η; the RL path's working value (paper: 0.01)
    rounds: int = 5  # checkpoint-selection rounds
    epochs_per_round: int = 10
    steps_per_epoch: int = 50
    meta_batch: int = 16
    outer_lr: float = 1e-3
    val_fraction: float = 0.2  # share of tasks held out for selection
    seed: int = 0


def _by_task(table: StreamTable) -> dict[str, np.ndarray]:
    if table.tasks is None:
        raise MoleError("meta-training needs a task column (--task-column) grouping the examples into tasks")
    idx: dict[str, list[int]] = {}
    for i, t in enumerate(table.tasks):
        idx.setdefault(t, []).append(i)
    return {t: np.array(v) for t, v in idx.items()}


def window_sampler(table: StreamTable, tasks: list[np.ndarray]):
    """K + M consecutive examples of one task per window, tasks drawn in proportion to their size."""
    x, y = torch.as_tensor(table.x), torch.as_tensor(table.y)
    sizes = torch.tensor([len(t) for t in tasks], dtype=torch.float64)
    rows_of = [torch.as_tensor(t) for t in tasks]  # each task's row indices, in stream order

    def sample(batch: int, k: int, m: int, generator: torch.Generator) -> Transitions:
        chosen = torch.multinomial(sizes, batch, replacement=True, generator=generator)
        rows = []
        for c in chosen.tolist():
            rows_c = rows_of[c]
            s = int(torch.randint(0, len(rows_c) - (k + m) + 1, (1,), generator=generator))
            rows.append(rows_c[s:s + k + m])
        index = torch.stack(rows)
        return as_transitions(x[index], y[index])

    return sample


def meta_train_stream(table: StreamTable, cfg: StreamTrainConfig, log=lambda s: None) -> dict:
    """The prior, the plain model and what selection saw. Returns a dict for ``save_stream_models``."""
    groups = _by_task(table)
    short = [t for t, v in groups.items() if len(v) < cfg.k + cfg.m]
    if short:
        raise MoleError(f"task(s) {', '.join(short[:5])} have fewer than K + M = {cfg.k + cfg.m} examples")
    names = sorted(groups)
    if len(names) < 2:
        raise MoleError(f"meta-training needs at least two tasks (one is held out for checkpoint selection); "
                        f"the task column holds one: {names[0]!r}")
    rng = np.random.default_rng(cfg.seed)
    rng.shuffle(names)
    n_val = min(len(names) - 1, max(1, int(round(cfg.val_fraction * len(names)))))
    val_names, train_names = names[:n_val], names[n_val:]
    train_rows = np.concatenate([groups[t] for t in train_names])
    model = Regressor.fit_scaling(RegressorConfig(table.x.shape[1], table.y.shape[1]), table.x[train_rows],
                                  table.y[train_rows])
    gen = torch.Generator().manual_seed(cfg.seed)
    theta = init_regressor(model.config, gen)
    plain = {k: v.clone() for k, v in theta.items()}
    sample = window_sampler(table, [groups[t] for t in train_names])
    val = window_sampler(table, [groups[t] for t in val_names])(256, cfg.k, cfg.m, torch.Generator().manual_seed(1))
    rounds, best = [], None
    for r in range(cfg.rounds):
        res = train_prior(model.loss, theta, sample, cfg.epochs_per_round, cfg.steps_per_epoch, gen, k=cfg.k,
                          m=cfg.m, meta_batch=cfg.meta_batch, inner_lr=cfg.inner_lr, outer_lr=cfg.outer_lr)
        theta = res.params
        pre, post = adapted_loss(model.loss, theta, val, cfg.k, cfg.m, cfg.inner_lr)
        rounds.append({"round": r + 1, "val_pre": pre, "val_post": post})
        log(f"round {r + 1}/{cfg.rounds}: held-out loss {pre:.4f} -> {post:.4f} after one step")
        if best is None or post < best[1]:
            best = ({k: v.clone() for k, v in theta.items()}, post, r + 1)
    # The plain model: supervised Adam on every training example, the same number of gradient steps.
    opt = adam([v.requires_grad_(True) for v in plain.values()], cfg.outer_lr)
    data = as_transitions(table.x[train_rows], table.y[train_rows])
    for _ in range(cfg.rounds * cfg.epochs_per_round * cfg.steps_per_epoch):
        pick = torch.randint(0, len(train_rows), (cfg.meta_batch * (cfg.k + cfg.m),), generator=gen)
        opt.zero_grad()
        model.loss(plain, data[pick]).backward()
        opt.step()
    plain = {k: v.detach() for k, v in plain.items()}
    return {"model": model, "prior": best[0], "plain": plain, "selected_round": best[2], "rounds": rounds,
            "config": cfg, "features": list(table.features), "target": table.target,
            "train_tasks": len(train_names), "val_tasks": len(val_names)}


def save_stream_models(result: dict, out: Path) -> tuple[Path, Path]:
    """``prior.safetensors`` and ``plain.safetensors`` in ``out``: weights, scaling, settings."""
    from safetensors.torch import save_file

    out.mkdir(parents=True, exist_ok=True)
    model: Regressor = result["model"]
    cfg: StreamTrainConfig = result["config"]
    meta = {"kind": "mole-stream", "regressor": json.dumps(model.config.to_dict()),
            "features": json.dumps(result["features"]), "target": result["target"],
            "training_config": json.dumps({"k": cfg.k, "m": cfg.m, "inner_lr": cfg.inner_lr}),
            "selected_round": str(result["selected_round"]), "rounds": json.dumps(result["rounds"])}
    paths = []
    for name, params in (("prior", result["prior"]), ("plain", result["plain"])):
        tensors = {**{f"param/{k}": v.contiguous() for k, v in params.items()},
                   **{f"scale/{k}": v.contiguous() for k, v in model.tensors().items()}}
        path = out / f"{name}.safetensors"
        save_file(tensors, str(path), metadata={**meta, "model": name})
        paths.append(path)
    return paths[0], paths[1]


def check_features(meta: dict, features, name: str) -> None:
    """The stream ``name`` has the features the model was trained on, in its order."""
    if list(json.loads(meta["features"])) != list(features):
        raise MoleError(f"the model was trained on features {json.loads(meta['features'])}, the stream "
                        f"{name!r} has {list(features)}")


def load_stream_model(path: Path, expect: str | None = None) -> tuple[Params, Regressor, dict]:
    """Weights, regressor and metadata of a `mole stream meta-train` file; ``expect`` ("prior" or
    "plain"): refuse the other model of the pair."""
    from safetensors import safe_open

    path = Path(path)
    if not path.is_file():
        raise MoleError(f"stream model {path} does not exist")
    try:
        with safe_open(str(path), framework="pt") as f:
            meta = f.metadata() or {}
            tensors = {k: f.get_tensor(k) for k in f.keys()}
    except Exception as err:  # safetensors raises its own error types
        raise MoleError(f"cannot read stream model {path}: {str(err).splitlines()[0]}") from None
    if meta.get("kind") != "mole-stream":
        raise MoleError(f"{path} is not a stream model (made by `mole stream meta-train`)")
    if expect is not None and meta.get("model") not in (expect, None):
        raise MoleError(f"stream model {path} is the {meta['model']} model; give the "
                        f"{'MAML prior (--prior)' if expect == 'prior' else 'plain model (--plain)'}")
    params = {k[len("param/"):]: v for k, v in tensors.items() if k.startswith("param/")}
    s = {k[len("scale/"):]: v for k, v in tensors.items() if k.startswith("scale/")}
    model = Regressor(RegressorConfig.from_dict(json.loads(meta["regressor"])), s["x_mean"], s["x_std"],
                      s["y_mean"], s["y_std"])
    return params, model, meta

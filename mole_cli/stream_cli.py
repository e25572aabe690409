"""`mole stream`: MOLe on a regression table whose regime changes (generate, meta-train, run, compare)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Optional

import typer

from mole_cli.errors import MoleError
from mole_cli.learning.online_optimizer import (
    PAPER_ANCHOR,
    PAPER_OPTIMIZER,
    check_anchor,
    parse_optimizer,
)
from mole_cli.options import (
    MaxGradNormOpt,
    OnlineAnchorOpt,
    OnlineOptimizerOpt,
    check_lr,
    check_method_options,
    check_positive,
)

stream_app = typer.Typer(help="MOLe on any regression stream with recurring regimes (prequential evaluation).",
                         no_args_is_help=True)

TargetOpt = Annotated[str, typer.Option("--target", help="Target column.")]
FeaturesOpt = Annotated[Optional[str], typer.Option("--features", help="Comma-separated feature columns \\[default: every other column].")]
KOpt = Annotated[Optional[int], typer.Option("--k", help="Window of recent examples per online update, every adapting method \\[default: the model's K].")]
TaskOpt = Annotated[Optional[str], typer.Option("--task-column", help="Column naming each example's regime (meta-training: required; runs: for matching accuracy).")]


def _features(text: str | None, target: str) -> list[str] | None:
    names = [c.strip() for c in text.split(",") if c.strip()] if text else None
    if names is None:
        return None
    if target in names:
        raise MoleError(f"--features names the target column {target!r}; a model cannot be given what it predicts")
    repeated = sorted({c for c in names if names.count(c) > 1})
    if repeated:
        raise MoleError(f"--features names {', '.join(repeated)} more than once")
    return names


def _out_dir(out: Path) -> None:
    """``out`` can be made and written, checked without creating anything."""
    if out.exists() and not out.is_dir():
        raise MoleError(f"output directory {str(out)!r} is a file; give a directory path")
    base = next(p for p in (out, *out.absolute().parents) if p.exists())
    if not base.is_dir():
        raise MoleError(f"output directory {str(out)!r} lies under the file {str(base)!r}; give a directory path")
    if not os.access(base, os.W_OK | os.X_OK):
        raise MoleError(f"output directory {str(out)!r} is not writable: {base} is not writable")


def _fresh(out: Path, force: bool) -> None:
    _out_dir(out)
    if out.exists() and any(out.iterdir()) and not force:
        raise MoleError(f"{out} already holds files; choose another --out or pass --force")


@stream_app.command("generate")
def generate(kind: Annotated[str, typer.Option("--kind", help="friedman (recurring abrupt drift) or point.")] = "friedman",
             out: Annotated[Path, typer.Option("--out", help="Output directory.")] = Path("runs/stream/data"),
             seeds: Annotated[int, typer.Option("--seeds", help="Test streams (seeds 0..N-1).")] = 5,
             n: Annotated[int, typer.Option("--n", help="Examples per test stream.")] = 2000,
             drift: Annotated[str, typer.Option("--drift", help="abrupt (recurring abrupt switches) or gradual (each switch spread over --width examples).")] = "abrupt",
             width: Annotated[int, typer.Option("--width", help="Examples a gradual switch spans.")] = 100,
             tasks: Annotated[int, typer.Option("--tasks", help="Meta-training tasks.")] = 60,
             per_task: Annotated[int, typer.Option("--per-task", help="Examples per meta-training task.")] = 200,
             force: Annotated[bool, typer.Option("--force", help="Overwrite existing files.")] = False) -> None:
    """Write train.parquet (meta-training tasks, other seeds) and test-sSEED.parquet (A/B/A/B streams)."""
    from mole_cli.stream.generate import (
        DRIFTS,
        KINDS,
        meta_train_table,
        stream,
        write_table,
    )

    if kind not in KINDS:
        raise MoleError(f"unknown stream kind {kind!r}; valid choices: {', '.join(KINDS)}")
    if drift not in DRIFTS:
        raise MoleError(f"unknown drift {drift!r}; valid choices: {', '.join(DRIFTS)}")
    for name, v in (("seeds", seeds), ("n", n), ("tasks", tasks), ("per-task", per_task), ("width", width)):
        if v < 1:
            raise MoleError(f"--{name} must be >= 1, got {v}")
    _fresh(out, force)
    out.mkdir(parents=True, exist_ok=True)
    write_table(meta_train_table(kind, tasks, per_task, seed=10_000), out / "train.parquet")
    for s in range(seeds):
        write_table(stream(kind, n, seed=s, drift=drift, width=width), out / f"test-s{s}.parquet")
    typer.echo(str(out))


@stream_app.command("meta-train")
def meta_train(data: Annotated[Path, typer.Option("--data", help="Training table (Parquet or CSV).")],
               target: TargetOpt, task_column: TaskOpt = None, features: FeaturesOpt = None,
               out: Annotated[Path, typer.Option("--out", help="Output directory.")] = Path("runs/stream/models"),
               k: Annotated[int, typer.Option("--k", help="Support window K.")] = 16,
               inner_lr: Annotated[float, typer.Option("--inner-lr", help="MAML inner step η.")] = 0.1,
               rounds: Annotated[int, typer.Option("--rounds", help="Checkpoint-selection rounds.")] = 5,
               epochs: Annotated[int, typer.Option("--epochs", help="Epochs per round.")] = 10,
               seed: Annotated[int, typer.Option("--seed", min=0, help="Random seed (>= 0).")] = 0,
               force: Annotated[bool, typer.Option("--force", help="Overwrite existing models.")] = False) -> None:
    """A MAML prior and a plain model from a table of examples grouped into tasks."""
    from mole_cli.stream.table import read_table
    from mole_cli.stream.train import (
        StreamTrainConfig,
        meta_train_stream,
        save_stream_models,
    )

    if task_column is None:
        raise MoleError("meta-training needs --task-column (the column grouping examples into tasks)")
    for name, v in (("k", k), ("rounds", rounds), ("epochs", epochs)):
        if v < 1:
            raise MoleError(f"--{name} must be >= 1, got {v}")
    check_lr("inner-lr", inner_lr)
    table = read_table(data, target, _features(features, target), task_column)
    _fresh(out, force)
    res = meta_train_stream(table, StreamTrainConfig(k=k, m=k, inner_lr=inner_lr, rounds=rounds,
                                                     epochs_per_round=epochs, seed=seed), log=typer.echo)
    prior, plain = save_stream_models(res, out)
    typer.echo(f"{prior}\n{plain}\nselected round {res['selected_round']} of {rounds}")


@stream_app.command("run")
def run(data: Annotated[Path, typer.Option("--data", help="Stream table (Parquet or CSV), in stream order.")],
        prior: Annotated[Path, typer.Option("--prior", help="prior.safetensors from `mole stream meta-train`.")],
        target: TargetOpt,
        method: Annotated[str, typer.Option("--method", help="mole, kshot, continued, plain or plain-online.")] = "mole",
        plain: Annotated[Optional[Path], typer.Option("--plain", help="plain.safetensors (plain, plain-online).")] = None,
        task_column: TaskOpt = None, features: FeaturesOpt = None,
        mixture: Annotated[str, typer.Option("--mixture", help="MOLe mixture settings key=value,... (see `mole trial --help`).")] = "",
        k: KOpt = None, max_grad_norm: MaxGradNormOpt = None, online_optimizer: OnlineOptimizerOpt = None,
        online_anchor: OnlineAnchorOpt = None,
        out: Annotated[Path, typer.Option("--out", help="Output directory.")] = Path("runs/stream/run"),
        force: Annotated[bool, typer.Option("--force", help="Overwrite a finished run.")] = False) -> None:
    """Prequential evaluation (predict, then learn) writing run.mcap, steps.parquet and summary.json."""
    from mole_cli.online.mixture_config import parse_mixture_settings
    from mole_cli.stream.run import STREAM_METHODS, run_stream
    from mole_cli.stream.table import read_table

    if method not in STREAM_METHODS:
        raise MoleError(f"unknown method {method!r}; valid choices: {', '.join(STREAM_METHODS)}")
    check_positive("k", k)
    check_lr("max-grad-norm", max_grad_norm, zero_ok=True)
    check_method_options(STREAM_METHODS[method], {"--mixture": mixture, "--max-grad-norm": max_grad_norm,
                                                  "--online-optimizer": online_optimizer,
                                                  "--online-anchor": online_anchor}, shown=method)
    parse_optimizer(online_optimizer or PAPER_OPTIMIZER)
    anchor = PAPER_ANCHOR if online_anchor is None else online_anchor
    check_anchor(anchor, "--online-anchor")
    settings = parse_mixture_settings(mixture)
    table = read_table(data, target, _features(features, target), task_column)
    _out_dir(out)
    if (out / "summary.json").exists() and not force:
        raise MoleError(f"{out} holds a finished run; choose another --out or pass --force")
    s = run_stream(table, method, prior, plain, out, mixture=settings, name=Path(data).stem, k=k,
                   max_grad_norm=max_grad_norm, online_optimizer=online_optimizer or PAPER_OPTIMIZER,
                   online_anchor=anchor)
    typer.echo(f"{out}: RMSE {s['rmse']:.4f}, {s['n_components']} component(s), {s['examples_per_s']:.0f} examples/s")


@stream_app.command("compare")
def compare(data: Annotated[list[Path], typer.Argument(help="Stream tables, one per seed.")],
            prior: Annotated[Path, typer.Option("--prior")], plain: Annotated[Path, typer.Option("--plain")],
            target: TargetOpt, task_column: TaskOpt = None, features: FeaturesOpt = None,
            methods: Annotated[str, typer.Option("--methods")] = "mole,kshot,continued,plain,plain-online",
            peers: Annotated[str, typer.Option("--peers", help="river peers: arf, hat ('' for none).")] = "arf,hat",
            mixture: Annotated[str, typer.Option("--mixture")] = "",
            k: KOpt = None, max_grad_norm: MaxGradNormOpt = None, online_optimizer: OnlineOptimizerOpt = None,
            online_anchor: OnlineAnchorOpt = None,
            out: Annotated[Path, typer.Option("--out")] = Path("runs/stream/compare"),
            force: Annotated[bool, typer.Option("--force")] = False) -> None:
    """Every method and river's adaptive regressors on the same streams: results.parquet and a table."""
    from mole_cli.online.mixture_config import parse_mixture_settings
    from mole_cli.stream.compare import PEERS, compare_streams, summary_table
    from mole_cli.stream.run import STREAM_METHODS
    from mole_cli.stream.table import read_table
    from mole_cli.stream.train import check_features, load_stream_model

    method_list = [m.strip() for m in methods.split(",") if m.strip()]
    peer_list = [p.strip() for p in peers.split(",") if p.strip()]
    if not method_list and not peer_list:
        raise MoleError(f"nothing to compare: --methods and --peers are both empty; valid methods: "
                        f"{', '.join(STREAM_METHODS)}; peers: {', '.join(PEERS)}")
    for what, names in (("--methods", method_list), ("--peers", peer_list)):
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise MoleError(f"{what} names {', '.join(repeated)} more than once")
    repeated = sorted({str(d) for d in data if data.count(d) > 1})
    if repeated:
        raise MoleError(f"stream table(s) {', '.join(repeated)} given more than once")
    for m in method_list:
        if m not in STREAM_METHODS:
            raise MoleError(f"unknown method {m!r}; valid choices: {', '.join(STREAM_METHODS)}")
    for p in peer_list:
        if p not in PEERS:
            raise MoleError(f"unknown peer {p!r}; valid choices: {', '.join(PEERS)}")
    if peer_list:
        try:
            import river  # noqa: F401
        except ImportError:
            raise MoleError("the river peers need river: pip install 'mole[stream]' (or --peers '')") from None
    check_positive("k", k)
    check_lr("max-grad-norm", max_grad_norm, zero_ok=True)
    parse_optimizer(online_optimizer or PAPER_OPTIMIZER)
    anchor = PAPER_ANCHOR if online_anchor is None else online_anchor
    check_anchor(anchor, "--online-anchor")
    settings = parse_mixture_settings(mixture)
    streams = [(Path(d).stem, read_table(d, target, _features(features, target), task_column)) for d in data]
    if method_list:  # every stream checked against the models before any is run
        for kind, path in (("prior", prior), ("plain", plain)):
            meta = load_stream_model(path, expect=kind)[2]
            for name, table in streams:
                check_features(meta, table.features, name)
    _fresh(out, force)
    df = compare_streams(streams, prior, plain, out, method_list, peer_list, mixture=settings, log=typer.echo, k=k,
                         max_grad_norm=max_grad_norm, online_optimizer=online_optimizer or PAPER_OPTIMIZER,
                         online_anchor=anchor)
    text = summary_table(df)
    (out / "summary.md").write_text(text + "\n")
    typer.echo(text)

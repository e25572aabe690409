"""`mole plot` figures (paper Fig. 5-11) from synthetic run artefacts written with `RunWriter`.

Each figure is checked through its `Plot` seam (what was drawn: areas, bars, lines and their data)
and through the file it writes (a whole PNG of a plausible size, a PDF when asked).
"""

from __future__ import annotations

import json
import shutil
import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mole_cli.errors import MoleError
from mole_cli.io.artefacts import RunMeta, RunWriter, StepRecord
from mole_cli.report.plots import (
    cumulative_figure,
    load_trial_curves,
    plot_cumulative,
    plot_returns,
    plot_training,
    returns_figure,
    training_figure,
)
from mole_cli.report.posteriors import (
    plot_posteriors,
    posterior_figure,
    read_posterior_trace,
)
from mole_cli.report.style import (
    FALLBACK_COLOURS,
    METHOD_COLOURS,
    method_colour,
    ordered_methods,
)

N_STEPS = 300
DT = 0.05  # seconds
SEGMENT_STARTS = (0, 100, 200)  # steps
TASKS = ("normal", "sign-negative", "normal")
CREATED_AT = (100, 200)  # steps at which the mixture grows
SCHEDULES = ("alternate100", "sign-negative")
METHODS = ("mbrl", "mole", "kshot")  # deliberately not in plotting order
SEEDS = (0, 1)
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def write_trial(out: Path, method: str = "mole", seed: int = 0, schedule: str = "alternate100",
                reward_offset: float = 0.0) -> Path:
    """A 300-step trial: 3 segments; for `mole` the mixture grows at steps 100 and 200."""
    rng = np.random.default_rng(seed)
    meta = RunMeta(env="cheetah", family="malfunction", schedule=schedule, method=method, seed=seed,
                   steps=N_STEPS, n_segments=len(SEGMENT_STARTS))
    with RunWriter(out, meta, start_ns=0, dt=DT, fsync=False) as run:
        for t in range(N_STEPS):
            segment = int(np.searchsorted(SEGMENT_STARTS, t, side="right") - 1)
            k = 1 + sum(t >= c for c in CREATED_AT) if method == "mole" else 1
            probs = rng.dirichlet(np.ones(k))
            run.write(StepRecord(
                t=t, task=TASKS[segment], segment=segment, obs=np.zeros(4), action=np.zeros(2),
                reward=reward_offset + float(rng.normal()), x=0.01 * t, probs=probs,
                active=int(np.argmax(probs)), n_components=k, created=method == "mole" and t in CREATED_AT,
                predicted_return=0.0, plan_ms=1.0, pred_mse=0.0, step_ms=1.0))
        run.finish()
    return out / "run.mcap"


@pytest.fixture(scope="module")
def compare_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A `mole compare`-like folder: one trial dir per schedule x method x seed, and results.parquet."""
    root = tmp_path_factory.mktemp("compare")
    for schedule in SCHEDULES:
        for i, method in enumerate(METHODS):
            for seed in SEEDS:
                write_trial(root / "runs" / f"{schedule}-{method}-{seed}", method, seed, schedule,
                            reward_offset=float(i))
    rows = [json.loads(p.read_text()) for p in sorted(root.rglob("summary.json"))]
    pd.DataFrame(rows).to_parquet(root / "results.parquet")
    return root


@pytest.fixture(scope="module")
def mole_run(compare_dir: Path) -> Path:
    return compare_dir / "runs" / "alternate100-mole-0" / "run.mcap"


def assert_png(path: Path, min_bytes: int = 20_000) -> None:
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert data[12:16] == b"IHDR" and data.rstrip().endswith(b"IEND\xaeB`\x82")
    width, height = struct.unpack(">II", data[16:24])
    assert 500 <= width <= 4000 and 300 <= height <= 4000, (width, height)
    assert len(data) >= min_bytes


# --- posteriors --------------------------------------------------------------------------------

def test_posterior_trace_pads_components_before_creation(mole_run: Path) -> None:
    trace = read_posterior_trace(mole_run)
    assert not trace.truncated
    assert trace.t.tolist() == list(range(N_STEPS))
    assert trace.probs.shape == (N_STEPS, 3)
    np.testing.assert_allclose(trace.probs.sum(axis=1), 1.0, atol=1e-9)
    assert np.all(trace.probs[:100, 1:] == 0) and np.all(trace.probs[100:200, 2] == 0)
    assert np.all(trace.probs[200:] > 0)
    assert trace.meta["method"] == "mole" and float(trace.meta["dt"]) == DT
    assert trace.task[150] == "sign-negative" and trace.segment[250] == 2


def test_posterior_figure_has_an_area_per_component_and_a_span_per_segment(mole_run: Path) -> None:
    trace = read_posterior_trace(mole_run)
    plot = posterior_figure(trace)
    assert len(plot.artists["areas"]) == 3  # final number of components
    spans = [(r.get_x(), r.get_x() + r.get_width()) for r in plot.artists["segments"]]
    assert spans == [(0.0, 100.0), (100.0, 200.0), (200.0, 300.0)]
    assert len(plot.artists["boundaries"]) == 2
    # Two distinct tasks -> two tint colours; the repeated "normal" reuses its colour.
    colours = [tuple(r.get_facecolor()) for r in plot.artists["segments"]]
    assert colours[0] == colours[2] != colours[1]
    task_legend = plot.figure.axes[0].get_legend()
    assert [t.get_text() for t in task_legend.get_texts()] == ["normal", "sign-negative"]
    # The planning strip covers each step exactly once, across the components used.
    planned = sum(w for c in plot.artists["active"] for _, _, w, _ in
                  (p.get_extents().bounds for p in c.get_paths()))
    assert len(plot.artists["active"]) == len(set(trace.active.tolist()))
    assert planned == pytest.approx(N_STEPS)
    title = plot.figure.get_suptitle()
    assert all(s in title for s in ("cheetah", "alternate100", "mole", "seed 0"))


def test_plot_posteriors_writes_png_and_pdf_beside_run(tmp_path: Path, mole_run: Path) -> None:
    run = tmp_path / "run.mcap"
    shutil.copy(mole_run, run)
    written = plot_posteriors(run, pdf=True)
    assert written == tmp_path / "posteriors.png"
    assert_png(written)
    assert (tmp_path / "posteriors.pdf").read_bytes()[:5] == b"%PDF-"
    (tmp_path / "posteriors.png").unlink()
    assert plot_posteriors(tmp_path) == written  # a run directory: its run.mcap, the figure beside it
    assert_png(written)


def test_a_directory_in_place_of_the_pdf_is_refused_before_the_png_is_written(tmp_path: Path, mole_run: Path) -> None:
    run = tmp_path / "run.mcap"
    shutil.copy(mole_run, run)
    (tmp_path / "f.pdf").mkdir()
    with pytest.raises(MoleError, match="f.pdf: it is a directory"):
        plot_posteriors(run, tmp_path / "f.png", pdf=True, overwrite=True)
    assert not (tmp_path / "f.png").exists()


def test_truncated_mcap_plots_what_is_readable(tmp_path: Path, mole_run: Path) -> None:
    data = mole_run.read_bytes()
    cut = tmp_path / "run.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    trace = read_posterior_trace(cut)
    assert trace.truncated
    assert 0 < len(trace.t) < N_STEPS
    assert trace.t.tolist() == list(range(len(trace.t)))  # a readable prefix, in order
    plot = posterior_figure(trace)
    assert "truncated" in plot.figure.get_suptitle()
    assert len(plot.artists["areas"]) == trace.probs.shape[1]


def test_plot_cli_refuses_a_truncated_run_unless_allow_partial(tmp_path: Path, mole_run: Path, capsys) -> None:
    from mole_cli.cli import main

    data = mole_run.read_bytes()
    cut = tmp_path / "run.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    with pytest.raises(SystemExit) as exit_info:
        main(["plot", "posteriors", str(cut)])
    assert exit_info.value.code == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "truncated" in err[0] and "--allow-partial" in err[0]
    assert not (tmp_path / "posteriors.png").exists()
    with pytest.raises(SystemExit) as exit_info:
        main(["plot", "posteriors", str(cut), "--allow-partial"])
    assert exit_info.value.code == 0
    assert_png(tmp_path / "posteriors.png")


def test_plot_cli_never_overwrites_a_figure_without_force(tmp_path: Path, mole_run: Path, capsys) -> None:
    from mole_cli.cli import main

    run = tmp_path / "run.mcap"
    shutil.copy(mole_run, run)
    out = tmp_path / "fig.png"
    out.write_bytes(b"keep me")
    with pytest.raises(SystemExit) as exit_info:
        main(["plot", "posteriors", str(run), "--out", str(out)])
    assert exit_info.value.code == 2
    assert "already exists; pass --force" in capsys.readouterr().err
    assert out.read_bytes() == b"keep me"
    with pytest.raises(SystemExit) as exit_info:
        main(["plot", "posteriors", str(run), "--out", str(out), "--force"])
    assert exit_info.value.code == 0
    assert_png(out)


def test_non_mixture_method_has_one_area(compare_dir: Path) -> None:
    plot = posterior_figure(read_posterior_trace(compare_dir / "runs" / "alternate100-kshot-0" / "run.mcap"))
    assert len(plot.artists["areas"]) == 1 and len(plot.artists["active"]) == 1


# --- returns -----------------------------------------------------------------------------------

def test_returns_figure_one_bar_per_method_per_schedule(compare_dir: Path) -> None:
    results = pd.read_parquet(compare_dir / "results.parquet")
    plot = returns_figure(results)
    bars = {b.get_gid(): b for b in plot.artists["bars"]}
    assert set(bars) == {f"{s}|{m}" for s in SCHEDULES for m in METHODS}
    assert len(plot.artists["bars"]) == len(SCHEDULES) * len(METHODS)
    for schedule in SCHEDULES:
        # Fixed method order left to right, whatever order the results came in.
        xs = [bars[f"{schedule}|{m}"].get_x() for m in ("mole", "kshot", "mbrl")]
        assert xs == sorted(xs)
        for method in METHODS:
            expected = results.query("schedule == @schedule and method == @method")["return"].mean()
            assert bars[f"{schedule}|{method}"].get_height() == pytest.approx(expected)
            assert bars[f"{schedule}|{method}"].get_facecolor()[:3] == pytest.approx(
                tuple(int(METHOD_COLOURS[method][i:i + 2], 16) / 255 for i in (1, 3, 5)))
    assert all(f"n = {len(SEEDS)} seeds" in ax.get_title() for ax in plot.figure.axes if ax.get_visible())


def test_plot_returns_default_output(tmp_path: Path, compare_dir: Path) -> None:
    results = tmp_path / "results.parquet"
    shutil.copy(compare_dir / "results.parquet", results)
    written = plot_returns(results)
    assert written == tmp_path / "figures" / "returns.png"
    assert_png(written, min_bytes=10_000)


def test_method_colours_are_fixed_and_unknown_methods_get_a_fallback() -> None:
    assert method_colour("mole") == METHOD_COLOURS["mole"]
    assert method_colour("my-method") in FALLBACK_COLOURS
    assert method_colour("my-method") == method_colour("my-method")
    assert ordered_methods(["zeta", "mbrl", "mole", "alpha", "mole"]) == ["mole", "mbrl", "alpha", "zeta"]


# --- cumulative --------------------------------------------------------------------------------

def test_cumulative_figure_one_line_per_method_per_schedule(compare_dir: Path) -> None:
    curves = load_trial_curves(compare_dir)
    assert len(curves) == len(SCHEDULES) * len(METHODS) * len(SEEDS)
    plot = cumulative_figure(curves)
    lines = {line.get_gid(): line for line in plot.artists["lines"]}
    assert set(lines) == {f"{s}|{m}" for s in SCHEDULES for m in METHODS}
    assert len(plot.artists["lines"]) == len(lines)
    assert len(plot.artists["bands"]) == len(lines)
    mine = [c for c in curves if c.panel == "sign-negative" and c.method == "kshot"]
    np.testing.assert_allclose(lines["sign-negative|kshot"].get_ydata(),
                               np.mean([c.cum_reward for c in mine], axis=0))
    # Two segment changes per schedule, at steps 100 and 200.
    assert sorted(b.get_xdata()[0] for b in plot.artists["boundaries"]) == [100, 100, 200, 200]


def test_plot_cumulative_writes_png(tmp_path: Path, compare_dir: Path) -> None:
    written = plot_cumulative(compare_dir, out=tmp_path / "cum.png")
    assert written == tmp_path / "cum.png"
    assert_png(written)


# --- training ----------------------------------------------------------------------------------

def training_log(iterations: int = 4, epochs: int = 3) -> pd.DataFrame:
    rows = []
    for it in range(iterations):
        for model in ("prior", "mbrl"):
            for epoch in range(epochs):
                rows.append(dict(iteration=it, epoch=epoch, model=model, train_loss=1.0 / (epoch + 1),
                                 val_pre=np.nan, val_post=np.nan, data_size=1600 * (it + 1), seconds=1.0))
        for model, base, gain in (("prior", 0.3, 0.03), ("mbrl", 0.25, 0.002)):
            pre = base - 0.01 * it
            rows.append(dict(iteration=it, epoch=-1, model=model, train_loss=np.nan, val_pre=pre,
                             val_post=pre - gain, data_size=1600 * (it + 1), seconds=2.0))
    return pd.DataFrame(rows)


def test_training_figure_has_four_lines_of_the_evaluation_rows() -> None:
    log = training_log()
    plot = training_figure(log)
    lines = {line.get_gid(): line for line in plot.artists["lines"]}
    assert set(lines) == {"prior|pre", "prior|post", "mbrl|pre", "mbrl|post"}
    evals = log[log["epoch"] == -1]
    for gid, line in lines.items():
        model, which = gid.split("|")
        rows = evals[evals["model"] == model]
        assert line.get_xdata().tolist() == rows["iteration"].tolist()
        np.testing.assert_allclose(line.get_ydata(), rows[f"val_{which}"])
    assert plot.figure.axes[0].get_ylabel().startswith("normalised MSE")


def test_plot_training_writes_png(tmp_path: Path) -> None:
    path = tmp_path / "training_log.parquet"
    training_log().to_parquet(path)
    written = plot_training(path)
    assert written == tmp_path / "training.png"
    assert_png(written, min_bytes=10_000)


def test_training_log_without_evaluation_rows_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "training_log.parquet"
    log = training_log()
    log[log["epoch"] >= 0].to_parquet(path)
    with pytest.raises(MoleError, match="epoch == -1"):
        plot_training(path)


# --- bad inputs --------------------------------------------------------------------------------

@pytest.mark.parametrize("plot_fn, name", [
    (plot_posteriors, "run.mcap"), (plot_returns, "results.parquet"),
    (plot_cumulative, "no-such-dir"), (plot_training, "training_log.parquet"),
])
def test_missing_input_is_a_one_line_mole_error(tmp_path: Path, plot_fn, name: str) -> None:
    with pytest.raises(MoleError) as err:
        plot_fn(tmp_path / name)
    assert str(tmp_path / name) in str(err.value) and "\n" not in str(err.value)


@pytest.mark.parametrize("plot_fn, name", [
    (plot_posteriors, "run.mcap"), (plot_returns, "results.parquet"), (plot_training, "training_log.parquet"),
])
def test_unreadable_input_is_a_one_line_mole_error(tmp_path: Path, plot_fn, name: str) -> None:
    path = tmp_path / name
    path.write_bytes(b"not a real file\n" * 10)
    with pytest.raises(MoleError) as err:
        plot_fn(path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_results_missing_a_column_names_it(tmp_path: Path) -> None:
    path = tmp_path / "results.parquet"
    pd.DataFrame({"schedule": ["a"], "method": ["mole"], "seed": [0]}).to_parquet(path)
    with pytest.raises(MoleError, match="return"):
        plot_returns(path)


def test_directory_without_trials_is_an_error(tmp_path: Path) -> None:
    (tmp_path / "half").mkdir()
    (tmp_path / "half" / "summary.json").write_text("{}")  # no steps.parquet: not a finished trial
    with pytest.raises(MoleError, match="no finished trials"):
        plot_cumulative(tmp_path)


def test_output_must_be_png(tmp_path: Path) -> None:
    path = tmp_path / "training_log.parquet"
    training_log().to_parquet(path)
    with pytest.raises(MoleError, match=r"\.png"):
        plot_training(path, out=tmp_path / "fig.jpg")

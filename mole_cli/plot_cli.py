"""`mole plot`: one command per figure, each reading run files and writing a PNG (and a PDF)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer

plot_app = typer.Typer(help="Figures from run files (paper Fig. 5-11).", no_args_is_help=True)

PdfOpt = Annotated[bool, typer.Option("--pdf", help="Also write a PDF beside the PNG.")]
OutPng = Annotated[Optional[Path], typer.Option(help="Output PNG.")]
ForceFig = Annotated[bool, typer.Option("--force", help="Overwrite an existing figure.")]


@plot_app.command("posteriors")
def plot_posteriors(run: Annotated[Path, typer.Argument(help="A run.mcap file or a trial's run directory.")], out: OutPng = None,
                    pdf: PdfOpt = False, force: ForceFig = False,
                    allow_partial: Annotated[bool, typer.Option(
                        "--allow-partial", help="Plot a truncated run.mcap (exit 0) instead of exit 1.")] = False) -> None:
    """Latent-task posterior over time as stacked areas, true task segments marked (Fig. 6, 8, 11)."""
    from mole_cli.report.posteriors import plot_posteriors as plot

    typer.echo(str(plot(run, out, pdf, overwrite=force, allow_partial=allow_partial)))


@plot_app.command("returns")
def plot_returns(results: Annotated[Path, typer.Argument(help="A results.parquet from mole compare.")],
                 out: OutPng = None, pdf: PdfOpt = False, force: ForceFig = False) -> None:
    """Mean return +- std per method, one panel per schedule (Fig. 5, 7, 10)."""
    from mole_cli.report import plots

    typer.echo(str(plots.plot_returns(results, out, pdf, overwrite=force)))


@plot_app.command("cumulative")
def plot_cumulative(directory: Annotated[Path, typer.Argument(help="A folder of trial run directories.")],
                    out: OutPng = None, pdf: PdfOpt = False, force: ForceFig = False) -> None:
    """Cumulative reward over time per method, mean over seeds (Fig. 11 right)."""
    from mole_cli.report import plots

    typer.echo(str(plots.plot_cumulative(directory, out, pdf, overwrite=force)))


@plot_app.command("training")
def plot_training(log: Annotated[Path, typer.Argument(help="A training_log.parquet from mole meta-train.")],
                  out: OutPng = None, pdf: PdfOpt = False, force: ForceFig = False) -> None:
    """Validation loss before and after one adapt step per meta-training iteration."""
    from mole_cli.report import plots

    typer.echo(str(plots.plot_training(log, out, pdf, overwrite=force)))


@plot_app.command("data-amount")
def plot_data_amount(results: Annotated[list[Path], typer.Argument(
                         help="results.parquet files of compares run with the priors of successive meta-train iterations.")],
                     out: Annotated[Path, typer.Option(help="Output PNG.")] = Path("data-amount.png"),
                     pdf: PdfOpt = False, force: ForceFig = False) -> None:
    """Test return against the meta-training data behind the prior (paper appendix)."""
    from mole_cli.report.data_amount import plot_data_amount as draw

    typer.echo(str(draw(results, out, pdf, overwrite=force)))

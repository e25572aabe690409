"""Figure plumbing shared by every `mole plot` figure: the `Plot` a builder returns, a canvas
without pyplot, atomic PNG/PDF writing, and reading a Parquet input with a one-line error."""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import pandas as pd
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mole_cli.errors import MoleError
from mole_cli.report.style import (
    SAVE_DPI,
)
from mole_cli.runtime import atomic_write_bytes


@dataclass
class Plot:
    """A built figure and its artists by role (e.g. "areas", "bars"), for tests and callers."""

    figure: Figure
    artists: dict[str, list[Artist]] = field(default_factory=dict)


def new_figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")  # inches
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, out: Path, pdf: bool = False, overwrite: bool = True) -> Path:
    """Write `fig` as a PNG at `out` (and a PDF beside it when `pdf`); returns the PNG path.
    Without `overwrite` an existing file is an error and nothing is written."""
    out = Path(out)
    if out.suffix == "":
        out = out.with_suffix(".png")
    if out.suffix.lower() != ".png":
        raise MoleError(f"figure output must be a .png file, got {out} (add --pdf for a PDF beside it)")
    formats = [("png", out)] + ([("pdf", out.with_suffix(".pdf"))] if pdf else [])
    existing = [str(path) for _, path in formats if path.exists()]
    if existing and not overwrite:
        raise MoleError(f"{', '.join(existing)} already exists; pass --force to overwrite it or choose another --out")
    folders = [str(path) for _, path in formats if path.is_dir()]
    if folders:  # checked for every format before any is written
        raise MoleError(f"cannot write figure {folders[0]}: it is a directory; choose another --out")
    rendered = []
    for fmt, path in formats:
        buf = io.BytesIO()
        fig.savefig(buf, format=fmt, dpi=SAVE_DPI)
        rendered.append((path, buf.getvalue()))
    for path, data in rendered:
        try:
            atomic_write_bytes(path, data)
        except OSError as err:
            raise MoleError(f"cannot write figure {path}: {err.strerror or err}") from None
    return out


def one_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0]}" if text else type(err).__name__


def read_parquet(path: Path, what: str, columns: Sequence[str]) -> pd.DataFrame:
    path = Path(path)
    if not path.is_file():
        raise MoleError(f"{what} not found: {path}")
    try:
        df = pd.read_parquet(path)
    except Exception as err:  # noqa: BLE001  (pyarrow raises several types for a bad file)
        raise MoleError(f"cannot read {what} {path}: {one_line(err)}") from None
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise MoleError(f"{what} {path} lacks columns {missing}; it has {list(df.columns)}")
    return df


MIN_LABEL_FRACTION = 0.07  # a segment narrower than this share of the x range gets no text label


def runs_of(values: Sequence[Any]) -> list[tuple[int, int, Any]]:
    """Maximal runs of equal values as (first index, end index exclusive, value)."""
    out: list[tuple[int, int, Any]] = []
    start = 0
    for i in range(1, len(values) + 1):
        if i == len(values) or values[i] != values[start]:
            out.append((start, i, values[start]))
            start = i
    return out


class PartialInput(MoleError):
    """The input file was cut short (a run still writing, or killed); exit code 1."""

    exit_code = 1

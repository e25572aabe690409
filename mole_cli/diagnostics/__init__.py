"""Measurements about the tasks and models, not part of any pipeline stage (``python -m mole_cli.diagnostics.NAME``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable

import typer

from mole_cli.errors import MoleError

#: The planner precision option of every diagnostic: auto (bf16 where the CPU multiplies bf16
#: natively, fp32 elsewhere: emulated bf16 is about 30x slower), fp32 or bf16.
PRECISION_OPT = typer.Option("auto", help="Planner precision: auto (bf16 where native, else fp32), fp32 or bf16.")


def emit_table(rows: list[dict], json_out: Path | None = None) -> None:
    """Print ``rows`` as a Markdown table on stdout; with ``json_out``, also keep them as JSON."""
    keys = list(rows[0])
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for r in rows:
        print("| " + " | ".join(f"{v:.4g}" if isinstance(v, float) else str(v) for v in r.values()) + " |")
    if json_out is not None:
        json_out.write_text(json.dumps(rows, indent=1))


def run_cli(entry: Callable[[], object]) -> None:
    """Run a diagnostic's Typer entry point: CPU set-up once, a MoleError as one line and exit 2."""
    from mole_cli.runtime import configure_cpu

    configure_cpu()
    try:
        entry()
    except MoleError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise SystemExit(2) from None

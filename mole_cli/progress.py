"""Rich progress on stderr (stdout stays clean for paths and tables)."""

from __future__ import annotations

import os
from contextlib import contextmanager
from typing import Iterator

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

_STDERR = Console(stderr=True)


@contextmanager
def progress() -> Iterator[Progress]:
    """A progress bar group on stderr; silent when MOLE_QUIET is set (workers, tests)."""
    bar = Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
        TimeElapsedColumn(), TimeRemainingColumn(), console=_STDERR,
        disable=bool(os.environ.get("MOLE_QUIET")), transient=False,
    )
    with bar:
        yield bar


def stderr_console() -> Console:
    return _STDERR

"""Progress on stderr (stdout stays clean for paths and tables): rich bars on a terminal, plain
periodic lines when stderr is a file or a pipe (a log, CI, ``nohup``), nothing under MOLE_QUIET."""

from __future__ import annotations

import os
import sys
import time
from contextlib import contextmanager
from typing import Iterator, TextIO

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
LINE_SECONDS = 10.0  # plain progress: at most one line per task this often, plus one when it completes


class LineProgress:
    """The part of ``rich.progress.Progress`` the stages use, as plain lines for a log file."""

    def __init__(self, stream: TextIO, every: float = LINE_SECONDS) -> None:
        self._stream, self._every = stream, every
        self._tasks: list[dict] = []

    def add_task(self, description: str, total: float | None = None, visible: bool = True) -> int:
        now = time.monotonic()
        self._tasks.append({"description": description, "total": total, "done": 0.0, "start": now,
                            "printed": now, "visible": visible})
        return len(self._tasks) - 1

    def advance(self, task_id: int, advance: float = 1.0) -> None:
        task = self._tasks[task_id]
        task["done"] += advance
        now = time.monotonic()
        finished = task["total"] is not None and task["done"] >= task["total"]
        if task["visible"] and (finished or now - task["printed"] >= self._every):
            task["printed"] = now
            total = "" if task["total"] is None else f"/{task['total']:g}"
            self._stream.write(f"{task['description']}: {task['done']:g}{total} "
                               f"({now - task['start']:.0f} s)\n")
            self._stream.flush()


@contextmanager
def progress() -> Iterator[Progress | LineProgress]:
    """A progress group on stderr: bars on a terminal, plain lines otherwise; silent when
    MOLE_QUIET is set (workers, tests)."""
    if not os.environ.get("MOLE_QUIET") and not _STDERR.is_terminal:
        yield LineProgress(sys.stderr)
        return
    bar = Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
        TimeElapsedColumn(), TimeRemainingColumn(), console=_STDERR,
        disable=bool(os.environ.get("MOLE_QUIET")), transient=False,
    )
    with bar:
        yield bar


def stderr_console() -> Console:
    return _STDERR

"""One writer per output folder, and replacing a finished run without ever losing it.

``claim_output(out, replace)`` takes an advisory lock (``fcntl.flock`` on ``out/.lock``) for the
whole run: a second run into the same folder is refused at once with a one-line error, and
touches nothing. With ``replace`` (``--force`` over a finished run) the new run is written into a
staging folder beside ``out`` and swapped in only once it is whole, so a run killed half-way
leaves the old run exactly as it was. Without it the run writes into ``out`` directly, so a
killed run leaves its partial ``run.mcap`` where the user looks for it.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import shutil
from pathlib import Path
from typing import Iterator

from mole_cli.errors import MoleError
from mole_cli.io.artefacts import CONFIG_NAME, MCAP_NAME, STEPS_NAME, SUMMARY_NAME

LOCK_NAME = ".lock"

#: What each kind of run writes at the top of its output folder. A folder holding files but none
#: of these (another kind of run, a source tree, ...) is refused, so that no run is written among
#: them; a run's own folder may hold other files beside its own (a user's notes, a TensorBoard log).
RUN_FILES: dict[str, frozenset[str]] = {
    "trial": frozenset({CONFIG_NAME, MCAP_NAME, STEPS_NAME, SUMMARY_NAME, "video.mp4"}),
    "meta-train": frozenset({"state.json", "data", "checkpoints", "training_log.parquet", "prior.safetensors",
                             "mbrl.safetensors"}),
    "compare": frozenset({"compare.json", "results.parquet", "summary.md", "trials", "figures"}),
}


def check_run_folder(out: Path, kind: str) -> None:
    """Refuse an ``out`` that holds files (hidden ones aside) but none of a ``kind`` run's."""
    out = Path(out)
    if not out.is_dir():
        return
    names = [p.name for p in out.iterdir() if not p.name.startswith(".")]
    foreign = sorted(n for n in names if n not in RUN_FILES[kind])
    if foreign and len(foreign) == len(names):
        others = [k for k, theirs in RUN_FILES.items() if k != kind and any(n in theirs for n in foreign)]
        what = f"a {others[0]} run" if others else "other files"
        shown = ", ".join(foreign[:3]) + (f" and {len(foreign) - 3} more" if len(foreign) > 3 else "")
        raise MoleError(f"{out} holds {what} ({shown}), not a {kind} run; choose a new or empty --out")


class OutputClaim:
    """The folder a run writes into (``path``), and ``commit`` to put it in place when whole."""

    def __init__(self, out: Path, staging: Path | None) -> None:
        self.out = out
        self.staging = staging
        self.committed = False

    @property
    def path(self) -> Path:
        return self.staging if self.staging is not None else self.out

    def commit(self) -> None:
        """Swap the staged run in place of the old one (a no-op when writing in place)."""
        if self.staging is None or self.committed:
            self.committed = True
            return
        old = self.out.parent / f".{self.out.name}.old-{os.getpid()}"
        os.rename(self.out, old)
        os.rename(self.staging, self.out)
        shutil.rmtree(old, ignore_errors=True)
        self.committed = True


def _lock(folder: Path) -> int:
    folder.mkdir(parents=True, exist_ok=True)
    fd = os.open(folder / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise MoleError(f"{folder} is in use by another mole run (pid {holder}); wait for it to finish "
                        "or choose another --out") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, str(os.getpid()).encode(), 0)
    return fd


@contextlib.contextmanager
def claim_output(out: Path, replace: bool) -> Iterator[OutputClaim]:
    """Hold ``out`` for one run; see the module docstring. Staging left by a killed run is removed."""
    out = Path(out)
    fd = _lock(out)
    claim = OutputClaim(out, None)
    try:
        for stale in out.parent.glob(f".{out.name}.new-*"):
            shutil.rmtree(stale, ignore_errors=True)  # we hold the lock: nobody else writes these
        if replace:
            claim.staging = out.parent / f".{out.name}.new-{os.getpid()}"
            claim.staging.mkdir()
        yield claim
    finally:
        if claim.staging is not None and not claim.committed:
            shutil.rmtree(claim.staging, ignore_errors=True)
        os.close(fd)  # releases the lock

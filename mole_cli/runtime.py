"""Process-level plumbing shared by the stages: output checks, atomic writes, CPU set-up, seeds."""

from __future__ import annotations

import ctypes
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from mole_cli.errors import MoleError

_CONFIGURED = False
_UMASK = os.umask(0)
os.umask(_UMASK)


def configure_cpu(threads: int | None = None) -> None:
    """Once per process: torch threads and glibc's malloc thresholds.

    Raising the mmap/trim thresholds stops glibc from mmap-ing and zero-filling every large
    tensor buffer anew (docs/PERFORMANCE.md: 1.2-2x in the planner, online step and MAML).
    """
    global _CONFIGURED
    if _CONFIGURED:
        return
    _CONFIGURED = True
    try:
        libc = ctypes.CDLL("libc.so.6")
        M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
        libc.mallopt(M_MMAP_THRESHOLD, 64 * 1024 * 1024)
        libc.mallopt(M_TRIM_THRESHOLD, 256 * 1024 * 1024)
    except (OSError, AttributeError):  # not glibc: nothing to tune
        pass
    threads = threads or int(os.environ.get("MOLE_THREADS", "0") or 0) or default_threads()
    torch.set_num_threads(threads)


MAX_THREADS = 8  # beyond this the batched MLPs stop getting faster (docs/PERFORMANCE.md)


def default_threads(cores: int | None = None, load: float | None = None) -> int:
    """Torch threads when neither ``--threads`` nor MOLE_THREADS says: every core (at most
    ``MAX_THREADS``) on an idle machine, one when other processes already keep the cores busy.
    Two busy processes with two threads each on two cores slow each other several-fold (the
    threads spin-wait for each other), one thread each does not (docs/results/speed.md).
    ``load``: how many other processes are running now (``other_running``), read when not given."""
    cores = cores or os.cpu_count() or 1
    load = other_running() if load is None else load
    return 1 if cores - load < 1.5 else max(1, min(cores, MAX_THREADS))


def other_running(samples: int = 5, spacing_s: float = 0.02) -> float:
    """Processes running or runnable besides this one, the median of a few instantaneous samples of
    /proc/loadavg's ``running/total`` field (the 1-minute load average lags a new neighbour by a
    minute); the 1-minute load average where /proc is absent, 0 where neither is."""
    import statistics
    import time

    counts = []
    for i in range(samples):
        try:
            with open("/proc/loadavg") as fh:
                counts.append(int(fh.read().split()[3].split("/")[0]) - 1)  # the reader itself runs
        except (OSError, IndexError, ValueError):
            try:
                return os.getloadavg()[0]
            except OSError:
                return 0.0
        if i + 1 < samples:
            time.sleep(spacing_s)
    return float(statistics.median(counts))


#: CPU flags of a native bf16 matmul (Intel AMX, AVX512-BF16 on Intel and AMD Zen 4).
BF16_CPU_FLAGS = ("amx_bf16", "avx512_bf16")


def native_bf16(device: str = "cpu", cpuinfo: str | None = None) -> str | None:
    """The reason bf16 planning is native here (a CPU flag, or a CUDA device that has it), or None."""
    if device.startswith("cuda"):
        return "cuda bf16" if torch.cuda.is_available() and torch.cuda.is_bf16_supported() else None
    if cpuinfo is None:
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            return None
    flags = next((line.split(":", 1)[1].split() for line in cpuinfo.splitlines() if line.startswith("flags")), [])
    return next((f for f in BF16_CPU_FLAGS if f in flags), None)


def resolve_precision(requested: str, device: str = "cpu", cpuinfo: str | None = None) -> str:
    """``auto`` -> bf16 where the matmul is native (there the bf16 planner, with its fp32
    re-scoring, picks the fp32 action at a fraction of the time), fp32 elsewhere (emulated bf16 is
    slower than fp32); fp32 and bf16 pass through."""
    if requested != "auto":
        return requested
    return "bf16" if native_bf16(device, cpuinfo) else "fp32"


def check_device(device: str) -> str:
    """``cpu``, ``cuda`` or ``cuda:N`` that this machine has; anything else is a one-line error."""
    import re

    if device == "cpu":
        return device
    if not re.fullmatch(r"cuda(:\d+)?", device):
        raise MoleError(f"unknown device {device!r}; valid choices: cpu, cuda, cuda:N")
    if not torch.cuda.is_available():
        raise MoleError(f"device {device!r} asked for, but this machine has no CUDA GPU "
                        f"(torch {torch.__version__}); valid choices here: cpu")
    index = int(device.split(":")[1]) if ":" in device else 0
    if index >= torch.cuda.device_count():
        raise MoleError(f"device {device!r} does not exist; this machine has {torch.cuda.device_count()} GPU(s)")
    return device


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    """Write via a temp file in the same folder, fsync, rename, fsync the folder.

    Readers see the old file, none, or all of ``data``: a kill mid-save never leaves a broken
    file in place of a good one.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the file the usual mode
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)
    return path


def _fsync_dir(folder: Path) -> None:
    try:  # makes the rename itself durable; not possible on every platform
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def read_config_file(path: Path) -> Any:
    """A recorded config (JSON); a missing or unreadable file is a one-line error."""
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise MoleError(f"config file {path} does not exist") from None
    except (OSError, ValueError) as err:
        raise MoleError(f"cannot read config file {path}: {err}") from None


def atomic_write_json(path: Path, obj: Any) -> Path:
    return atomic_write_bytes(path, (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode())


def check_writable_dir(path: Path) -> None:
    """Create ``path`` (a directory) or fail with one line if it cannot be written."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise MoleError(f"output directory {str(path)!r} is a file; give a directory path")
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=path, prefix=".probe.", delete=True)
        probe.close()
    except OSError as err:
        raise MoleError(f"output directory {str(path)!r} is not writable: {err.strerror or err}") from None


def check_output_file(path: Path, force: bool) -> None:
    """Refuse to overwrite an existing file unless ``force``, and a directory always; check its
    folder is writable."""
    path = Path(path)
    if path.is_dir():
        raise MoleError(f"{str(path)!r} is a directory; give a file path")
    if path.exists() and not force:
        raise MoleError(f"{str(path)!r} already exists; pass --force to overwrite it")
    check_writable_dir(path.parent)


def derive_seeds(seed: int, n: int, stream: int = 0) -> list[int]:
    """``n`` independent 32-bit seeds from (seed, stream), via numpy's SeedSequence."""
    ss = np.random.SeedSequence([int(seed), int(stream)])
    return [int(s.generate_state(1)[0]) for s in ss.spawn(n)]


def library_versions() -> dict[str, str]:
    """The versions a run's numbers depend on: the physics, the kernels and mole itself (NumPy is
    left open, and an environment may hold another MuJoCo than the pinned one)."""
    import platform

    import mujoco

    from mole_cli import __version__

    return {"mole": __version__, "python": platform.python_version(), "torch": torch.__version__,
            "mujoco": mujoco.__version__, "numpy": np.__version__}

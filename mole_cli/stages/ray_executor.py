"""`mole compare --executor ray`: the sweep's trials as Ray tasks, on a local Ray or a cluster.

Each trial is one task that reserves ``threads`` CPUs and runs exactly what a pool worker runs
(``run_trial`` on the config's JSON), writing into the sweep's folder: on a cluster that folder
must be on a file system every node sees. Finished trials are skipped by the caller, so a sweep
interrupted here resumes with the same command, on either executor; the results are the pool's,
since a trial's numbers depend on its config and thread count alone.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable, Sequence

from mole_cli.errors import MoleError


def _trial_task(config_json: str, out: str, threads: int) -> dict[str, Any]:
    """Ray task body: one trial, torch threads fixed as in a pool worker."""
    os.environ["MOLE_THREADS"] = str(threads)
    os.environ["MOLE_QUIET"] = "1"
    import json

    from mole_cli.config import TrialConfig
    from mole_cli.stages.trial import run_trial

    return run_trial(TrialConfig(**json.loads(config_json)), Path(out), force=True, show_progress=False).summary


#: Seconds to wait for a cluster's port to answer before calling it unreachable: ``ray.init``
#: itself retries an address that does not answer for minutes.
CONNECT_TIMEOUT_S = 5.0


def check_ray_address(address: str | None) -> None:
    """Refuse an ``--ray-address`` that is not ``auto`` or HOST:PORT (``ray://`` allowed), or
    whose port does not answer within ``CONNECT_TIMEOUT_S``."""
    import socket

    if address is None or address == "auto":
        return
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise MoleError(f"--ray-address must be auto or HOST:PORT (e.g. 10.0.0.5:6379), got {address!r}")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as err:
        raise MoleError(f"cannot reach a Ray cluster at {address!r}: {err.strerror or err}") from None


def run_on_ray(todo: Sequence[Any], threads: int, address: str | None,
               on_done: Callable[[Any, BaseException | None], None]) -> None:
    """Run every trial of ``todo`` (``Trial`` objects) as a Ray task; ``on_done(trial, error)``
    after each. ``address``: None starts a local Ray for the sweep, ``auto`` or ``HOST:PORT``
    joins a running cluster. Ctrl-C cancels the tasks not yet finished."""
    try:
        import ray
    except ImportError:
        raise MoleError("--executor ray needs Ray: pip install 'mole[ray]'") from None
    started_here = not ray.is_initialized()
    if started_here:
        try:
            ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False)
        except ConnectionError as err:
            raise MoleError(f"cannot reach a Ray cluster at {address!r}: {err}") from None
    task = ray.remote(num_cpus=threads, max_retries=0)(_trial_task)
    pending = {task.remote(t.config.to_json(), str(t.out), threads): t for t in todo}
    try:
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                trial = pending.pop(ref)
                try:
                    ray.get(ref)
                    on_done(trial, None)
                except ray.exceptions.RayTaskError as err:
                    on_done(trial, err.cause if err.cause is not None else err)
    except KeyboardInterrupt:
        for ref in pending:
            ray.cancel(ref)
        raise
    finally:
        if started_here:
            ray.shutdown()

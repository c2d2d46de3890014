"""Where a sweep runs: a LocalCluster on this machine, or SGE / SLURM jobs behind a TLS scheduler;
and the warm-up task that compiles the kernel on one worker before the others start.
"""

from __future__ import annotations

import os
import shlex
import time
import warnings
from pathlib import Path
from typing import Any

from mav.evolver.experiment_options import build_experiment
from mav.evolver.run import evolve
from mav.shared.errors import MavError
from mav.shared.files import (
    make_dirs,
    write_error,
)

TLS_DIR = ".dask-tls"  # the batch cluster's temporary TLS certificates, shared with the jobs


def warm_numba_cache() -> float:
    """Compile (or load from numba's cache) the kernel in this process; returns the seconds taken.

    Run on one worker before the others start (``run_study``): after a change of the kernel, or
    with a fresh NUMBA_CACHE_DIR, the others then load the cache instead of all compiling cold.
    """
    import tempfile

    t = time.perf_counter()
    exp = build_experiment({"generations": 1, "validation_epochs": 1, "epochs": 1})
    with tempfile.TemporaryDirectory(prefix="mav-warm-") as tmp:
        evolve(exp, Path(tmp) / "run")
    return time.perf_counter() - t


def warm_task() -> dict[str, Any]:
    """``warm_numba_cache`` as a Dask task (a plain dict back)."""
    import numba

    numba.set_num_threads(1)
    return {"seconds": warm_numba_cache(), "pid": os.getpid()}



def local_cluster(workers: int | None = None) -> Any:
    """One single-threaded worker process per core, bound to 127.0.0.1.

    Dask's HTTP server (dashboard, health checks) always starts; it is asked for any free port on
    127.0.0.1, so a second sweep on the machine gets no "Port 8787 is already in use" warning.
    """
    from distributed import LocalCluster

    if workers is not None and workers < 1:
        raise MavError("--workers must be at least 1")
    n = workers or os.cpu_count() or 1
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # port notices; the address is logged below
        return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                            dashboard_address="127.0.0.1:0", worker_dashboard_address="127.0.0.1:0")


def jobqueue_cluster(kind: str, *, tls_dir: Path | str, queue: str | None = None, cores: int = 1,
                     memory: str = "2GB", walltime: str | None = None, project: str | None = None,
                     pe: str | None = None, resource_spec: str | None = None,
                     prologue: list[str] | None = None, numba_cache_dir: str | None = None,
                     interface: str | None = None, listen_host: str | None = None) -> Any:
    """An SGECluster or SLURMCluster whose jobs run ``cores`` single-threaded workers each.

    The scheduler listens on the network (the nodes must reach it), so it speaks TLS with mutual
    authentication: ``Security.temporary()`` makes a fresh certificate authority and key for this
    sweep, written to ``tls_dir`` (a folder on the shared file system, readable by the user only)
    for the jobs. Without the key nobody can connect a client or a worker. Nothing is submitted
    until ``.scale(jobs=N)``; ``.job_script()`` shows what would be. ``listen_host`` binds the
    scheduler to one address (``--print-job-script`` uses 127.0.0.1: it only prints).
    """
    from dask_jobqueue import SGECluster, SLURMCluster
    from distributed.security import Security

    if cores < 1:
        raise MavError("--cores must be at least 1")
    lines = list(prologue or [])
    if numba_cache_dir:
        lines.append(f"export NUMBA_CACHE_DIR={shlex.quote(str(numba_cache_dir))}")
    lines.append("export NUMBA_NUM_THREADS=1")
    tls_dir = make_dirs(Path(tls_dir).absolute())
    try:
        os.chmod(tls_dir, 0o700)  # holds the private key
    except OSError as e:
        raise write_error(tls_dir, e) from None
    common: dict[str, Any] = dict(cores=cores, processes=cores, memory=memory, job_name="mav-sweep",
                                  job_script_prologue=lines, security=Security.temporary(),
                                  protocol="tls://", shared_temp_directory=str(tls_dir),
                                  # the scheduler must be reachable from the nodes; its HTTP server
                                  # (dashboard, health) stays on localhost, on a free port
                                  scheduler_options={"dashboard_address": "127.0.0.1:0",
                                                     **({"host": listen_host} if listen_host else {})},
                                  interface=interface)
    if queue:
        common["queue"] = queue
    if walltime:
        common["walltime"] = walltime
    if project:
        common["account" if kind == "slurm" else "project"] = project
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)
            if kind == "sge":
                extra = [f"-pe {pe} {cores}"] if pe else []
                return SGECluster(resource_spec=resource_spec or f"h_vmem={memory}",
                                  job_extra_directives=extra, **common)
            if kind == "slurm":
                return SLURMCluster(**common)
    except ValueError as e:
        raise MavError(f"--cluster {kind}: {e}") from None
    except OSError as e:
        raise write_error(tls_dir, e) from None
    raise MavError(f"unknown --cluster {kind!r}: choose sge or slurm")

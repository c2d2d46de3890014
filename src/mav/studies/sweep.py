"""Studies: grids of runs on Dask (the paper's simulations A, B and C, section III).

A study file (TOML) names a base experiment and one or more grids; every combination of a grid's
architectures, seeds and listed parameter values is one run with its own run directory
``OUT/<run name>/`` (``mav.evolver.run``). ``run_study`` takes a Dask client, whatever cluster is
behind it (a LocalCluster, an existing scheduler, SGE or SLURM jobs), and is resumable:

- finished runs (checkpoint at the last generation, champion written) are skipped;
- interrupted runs resume from their checkpoints (``evolve(..., resume=True)``);
- a run that fails (a bad value in the grid, an error while running) is recorded with its error in
  the manifest and does not stop the others; the next sweep tries it again.

Tasks run ``run_task`` in-process on a worker with numba at 1 thread and return plain dicts; the
study manifest ``OUT/study.json`` is JSON, written atomically after every change. Nothing is pickled
to disk.

The study file and its plan are ``mav.studies.study``, the manifest ``mav.studies.manifest``, the
clusters ``mav.studies.clusters``; the run directories are ``mav.shared.rundir``'s.
"""

from __future__ import annotations

import math
import os
import socket
import time
import traceback
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mav.evolver.run import evolve
from mav.shared.config import Experiment
from mav.shared.errors import MavError
from mav.shared.files import atomic_write_text as atomic_write_text  # re-exported
from mav.shared.files import make_dirs
from mav.shared.individual import load_individual
from mav.shared.rundir import CHAMPION
from mav.shared.rundir import LOCK as LOCK  # re-exported
from mav.shared.rundir import state as rundir_state
from mav.shared.rundir.history import rows_written
from mav.shared.rundir.lock import RunLock as RunLock  # re-exported
from mav.shared.waits import long_wait
from mav.studies.clusters import TLS_DIR as TLS_DIR  # re-exported
from mav.studies.clusters import jobqueue_cluster as jobqueue_cluster  # re-exported
from mav.studies.clusters import local_cluster as local_cluster  # re-exported
from mav.studies.clusters import warm_numba_cache as warm_numba_cache  # re-exported
from mav.studies.clusters import warm_task
from mav.studies.manifest import MANIFEST as MANIFEST  # re-exported
from mav.studies.manifest import STUDY_COPY, Manifest, RunRecord, read_manifest
from mav.studies.manifest import load_manifest as load_manifest  # re-exported
from mav.studies.study import MAX_RUNS as MAX_RUNS  # re-exported
from mav.studies.study import RunPlan, Study
from mav.studies.study import axis_token as axis_token  # re-exported
from mav.studies.study import grid_size as grid_size  # re-exported
from mav.studies.study import load_study as load_study  # re-exported
from mav.studies.study import parse_study as parse_study  # re-exported

# ----------------------------------------------------------------------------- a run's task


def run_state(run_dir: Path, exp: Experiment) -> tuple[str, int, str | None]:
    """What is on disk for a planned run: (state, generations done, problem), read by
    ``mav.shared.rundir.state.run_state`` (its docstring says the states); the checkpoint is not
    checked in full here: the run's ``evolve`` does that."""
    state = rundir_state.run_state(run_dir, exp)
    return state.kind, state.done, state.problem


class _StopPoll:
    """``should_stop`` for evolve on a worker: polls the study's Dask Event at most once a second.

    If the scheduler cannot be reached (the sweep was killed), the run stops and checkpoints.
    """

    def __init__(self, event_name: str | None, lock: RunLock) -> None:
        self.event_name, self.lock = event_name, lock
        self.last = time.monotonic()
        self.event = None

    def __call__(self) -> bool:
        now = time.monotonic()
        self.lock.beat()  # at most every BEAT_S
        if now - self.last < 1.0:
            return False
        return self.poll_now()

    def poll_now(self) -> bool:
        """Ask the scheduler now."""
        self.last = time.monotonic()
        if self.event_name is None:
            return False
        try:
            if self.event is None:
                from distributed import Event

                self.event = Event(self.event_name)
            return bool(self.event.is_set())
        except Exception:
            return True


def _champion_summary(run_dir: Path) -> dict[str, Any]:
    try:
        champ = load_individual(run_dir / CHAMPION)
    except MavError:
        return {}
    v = champ.validation
    out: dict[str, Any] = {"champion_generation": champ.generation, "champion_fitness": champ.fitness}
    if v is not None:
        out.update(champion_success_rate=v.success_rate, champion_ci95=list(v.ci95),
                   champion_validation_fitness=v.fitness)
    return out


def run_task(spec: dict[str, Any]) -> dict[str, Any]:
    """One run, in-process on a Dask worker (numba at 1 thread); returns a plain dict.

    spec: {"name", "run_dir", "experiment" (a resolved Experiment as JSON-mode dict),
    "stop_event" (the Dask Event name, or None)}. Never raises: errors come back as
    ``status="failed"`` with ``error``.
    """
    t0 = time.perf_counter()
    out: dict[str, Any] = {"name": spec.get("name"), "status": "failed", "error": None,
                           "host": socket.gethostname(), "pid": os.getpid()}
    try:
        import numba

        numba.set_num_threads(1)
        exp = Experiment.model_validate(spec["experiment"])
        run_dir = make_dirs(spec["run_dir"])
        with RunLock(run_dir, wait_s=30.0) as lock:
            state, done, problem = run_state(run_dir, exp)
            out.update(start_state=state, start_generation=done)
            if state == "conflict":
                raise MavError(problem)
            stop = _StopPoll(spec.get("stop_event"), lock)
            if state != "finished" and stop.poll_now():
                out.update(status="interrupted" if state == "resume" else "pending",
                           generations_done=done, evolve_s=0.0)
            elif state != "finished":
                if state == "restart":
                    rundir_state.clear(run_dir)
                t_ev = time.perf_counter()
                res = evolve(exp, run_dir, resume=state == "resume", should_stop=stop)
                out.update(status=res.status, generations_done=res.generations_done, run_wall_s=res.wall_s,
                           kernel_s=res.kernel_s, agent_steps=res.agent_steps,
                           evolve_s=time.perf_counter() - t_ev)
            else:
                out.update(status="finished", generations_done=done, evolve_s=0.0)
        out.update(_champion_summary(run_dir))
    except MavError as e:
        out["error"] = str(e)
    except Exception as e:  # isolate the run: report, do not crash the worker or the study
        out["error"] = f"{type(e).__name__}: {e}"
        out["traceback"] = traceback.format_exc(limit=8)
    out["task_s"] = time.perf_counter() - t0
    return out


# ----------------------------------------------------------------------------- the sweep


@dataclass
class SweepStatus:
    """A snapshot for the live display."""

    records: list[RunRecord]
    running: dict[str, int]  # name -> generations done so far
    started: float
    generations_this_session: int
    generations_left: int

    def count(self, status: str) -> int:
        return sum(r.status == status for r in self.records)

    @property
    def seconds_left(self) -> float | None:
        """Remaining generations at this session's overall rate (None before any progress)."""
        el = time.time() - self.started
        if self.generations_this_session <= 0 or el <= 0:
            return None
        return self.generations_left / (self.generations_this_session / el)


@dataclass
class StudyResult:
    """How a sweep ended."""

    out_dir: Path
    records: list[RunRecord]
    interrupted: bool
    wall_s: float
    session: dict[str, Any]

    def count(self, status: str) -> int:
        return sum(r.status == status for r in self.records)


def _lock_since(run_dir: Path) -> float:
    try:
        return (run_dir / LOCK).stat().st_mtime
    except OSError:
        return -math.inf


def run_study(study: Study, out_dir: Path | str, client: Any, *,
              on_update: Callable[[SweepStatus], None] | None = None,
              should_stop: Callable[[], bool] | None = None, poll_s: float = 0.5,
              cluster_info: str = "", warm_up: bool = True,
              connect: Callable[[int], tuple[Any, str]] | None = None) -> StudyResult:
    """Run every unfinished run of ``study`` under ``out_dir`` on the Dask ``client``.

    ``client`` may be None when nothing is left to run, or when ``connect`` is given: it is called
    with the number of runs left (returning the client and a description) only if runs are left,
    once the study directory is written. ``should_stop`` is polled every ``poll_s``:
    once true, runs not started are cancelled and running ones checkpoint and return. With
    ``warm_up``, one worker loads (or compiles) the kernel before the runs are submitted.
    """
    sweep = _Sweep(study, Path(out_dir).absolute(), client, cluster_info, warm_up)
    if sweep.todo and client is None and connect is not None:
        # the study directory is written (so a read-only or full disk is known) before a cluster starts
        sweep.client, sweep.session["cluster"] = connect(len(sweep.todo))
    sweep.submit()
    try:
        while sweep.pending:
            if should_stop is not None and not sweep.interrupted and should_stop():
                sweep.stop()
            sweep.collect(poll_s)
            if on_update is not None:
                on_update(sweep.snapshot())
    finally:
        sweep.close()
    if on_update is not None:
        on_update(SweepStatus(sweep.records, {}, sweep.t0, sweep.finished_gens, 0))
    return StudyResult(sweep.out, sweep.records, sweep.interrupted, time.time() - sweep.t0, sweep.session)


class _Sweep:
    """The state of one ``run_study`` call: records, futures, the manifest, the stop event."""

    def __init__(self, study: Study, out: Path, client: Any, cluster_info: str, warm_up: bool = True) -> None:
        self.study, self.out, self.client, self.warm_up = study, out, client, warm_up
        plan = study.plan(out)
        old = read_manifest(out) if out.is_dir() else None
        if old is not None and old.get("study") != study.name:
            raise MavError(f"{out} holds the study {old.get('study')!r}, not {study.name!r}: choose another --out")
        self.manifest = Manifest(study, out, old)
        self.t0 = time.time()
        self.records: list[RunRecord] = []
        self.todo: list[RunPlan] = []
        for p in plan:
            self.records.append(self._record(p))
        self.by_name = {r.name: r for r in self.records}
        self.session: dict[str, Any] = {"started": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(self.t0)),
                                        "cluster": cluster_info, "submitted": len(self.todo)}
        # nothing to run and nothing new to say: write nothing (a finished study on a read-only or
        # full disk still reports, and its files keep their times)
        self.quiet = not self.todo and old is not None and self.manifest.unchanged(self.records) and (
            not study.source_text or _same_text(out / STUDY_COPY, study.source_text))
        if not self.quiet:
            make_dirs(out)
            if study.source_text and not _same_text(out / STUDY_COPY, study.source_text):
                atomic_write_text(out / STUDY_COPY, study.source_text)
            self.manifest.write(self.records, self.session)
        self.futures: dict[Any, RunPlan] = {}
        self.pending: set[Any] = set()
        self.submitted_at: dict[str, float] = {}
        self.start_done = {p.name: self.by_name[p.name].generations_done for p in self.todo}
        self.gens_left_start = sum(max(0, p.experiment.generations - self.start_done[p.name]) for p in self.todo)
        self.finished_gens = 0
        self.dispatch: list[float] = []  # submit-to-result minus task time (includes queueing)
        self.setup: list[float] = []  # task time outside evolve (state check, lock, champion)
        self.interrupted = False
        self.stop_event = None
        self.last_manifest = 0.0

    def _record(self, p: RunPlan) -> RunRecord:
        """The run's line, from what is on disk; runs left to do go to ``self.todo``."""
        old = self.manifest.old_runs.get(p.name, {})
        rec = RunRecord(p.name, p.params, p.experiment.generations if p.experiment else None,
                        attempts=int(old.get("attempts", 0)))
        if p.experiment is None:
            rec.status, rec.error = "failed", p.error
            return rec
        state, rec.generations_done, problem = run_state(p.run_dir, p.experiment)
        if state == "finished":
            rec.status = "finished"
            rec.info = {k: v for k, v in old.items() if k not in RunRecord.__dataclass_fields__ and k != "status"}
            rec.info.update(_champion_summary(p.run_dir))
        elif state == "conflict":
            rec.status, rec.error = "failed", problem
        else:
            rec.status = "interrupted" if state == "resume" else "pending"
            self.todo.append(p)
        return rec

    def submit(self) -> None:
        if not self.todo:
            return
        if self.client is None:
            raise MavError("run_study needs a Dask client when runs are left to do")
        from distributed import Event

        event_name = f"mav-stop-{self.study.name}-{uuid.uuid4().hex[:10]}"
        self.stop_event = Event(event_name, client=self.client)
        if self.warm_up:
            # one worker compiles (or loads) the kernel first; the others then load numba's cache
            # instead of all compiling it cold at once (they share NUMBA_CACHE_DIR or the source tree)
            try:
                with long_wait("loading the kernel on one worker (it compiles there if it is not cached yet; "
                               "the other workers then load it)"):
                    self.session["warm_up_s"] = self.client.submit(warm_task, pure=False).result()["seconds"]
            except Exception as e:
                self.session["warm_up_error"] = f"{type(e).__name__}: {e}"
        for i, p in enumerate(self.todo):
            spec = {"name": p.name, "run_dir": str(p.run_dir), "experiment": p.experiment.model_dump(mode="json"),
                    "stop_event": event_name}
            f = self.client.submit(run_task, spec, key=f"mav-run-{p.name}-{uuid.uuid4().hex[:8]}", pure=False,
                                   priority=len(self.todo) - i)
            self.futures[f] = p
            self.submitted_at[f.key] = time.time()
        self.pending = set(self.futures)

    def _processing(self) -> set[str]:
        try:
            return {k for ks in self.client.processing().values() for k in ks}
        except Exception:
            return set()

    def stop(self) -> None:
        """Cancel what has not reached a worker; the rest sees the event, checkpoints and returns."""
        self.interrupted = True
        self.stop_event.set()
        keys = self._processing()
        not_sent = [f for f in self.pending if f.key not in keys]
        self.client.cancel(not_sent)
        self.pending.difference_update(not_sent)

    def collect(self, timeout: float) -> None:
        """Wait up to ``timeout`` for runs to end and record them."""
        from distributed import wait

        try:
            done, _ = wait(list(self.pending), timeout=timeout, return_when="FIRST_COMPLETED")
        except TimeoutError:
            done = set()
        for f in done:
            self.pending.discard(f)
            self._record_result(f)
        if done or time.time() - self.last_manifest > 5.0:
            self.manifest.write(self.records, {**self.session, "wall_s": time.time() - self.t0})
            self.last_manifest = time.time()

    def _record_result(self, f: Any) -> None:
        p = self.futures[f]
        rec = self.by_name[p.name]
        rec.attempts += 1
        try:
            res = f.result()
        except Exception as e:  # run_task itself never raises: this is a lost worker or a cancel
            res = {"status": "failed", "error": f"{type(e).__name__}: {e}"}
        rec.status = res.get("status", "failed")
        rec.error = res.get("error")
        rec.generations_done = int(res.get("generations_done", rec.generations_done))
        self.finished_gens += max(0, rec.generations_done - self.start_done[p.name])
        self.start_done[p.name] = rec.generations_done
        rec.info = {k: v for k, v in res.items() if k not in ("name", "status", "error", "generations_done")}
        if "task_s" in res:
            self.dispatch.append(time.time() - self.submitted_at[f.key] - float(res["task_s"]))
            if "evolve_s" in res:
                self.setup.append(float(res["task_s"]) - float(res["evolve_s"]))

    def snapshot(self) -> SweepStatus:
        keys = self._processing()
        running = {}
        for f in self.pending:
            p = self.futures[f]
            # processing = sent to a worker (maybe queued there); a fresh lock says it has started
            if f.key in keys and _lock_since(p.run_dir) >= self.t0 - 1.0:
                running[p.name] = rows_written(p.run_dir)
                self.by_name[p.name].status = "running"
        progress = self.finished_gens + sum(max(0, g - self.start_done[n]) for n, g in running.items())
        return SweepStatus(self.records, running, self.t0, progress, max(0, self.gens_left_start - progress))

    def close(self) -> None:
        """Final manifest; if tasks are left (an exception, a second interrupt), ask them to stop."""
        if self.pending and self.stop_event is not None:
            try:
                self.stop_event.set()
            except Exception:
                pass
        for r in self.records:
            if r.status == "running":
                r.status = "interrupted"
        ran = [self.by_name[p.name] for p in self.futures.values()]
        self.session.update(wall_s=time.time() - self.t0, generations=self.finished_gens,
                            finished=sum(r.status == "finished" for r in ran),
                            failed=sum(r.status == "failed" for r in ran), interrupted=self.interrupted)
        if self.dispatch:
            self.session["min_dispatch_s"] = min(self.dispatch)
        if self.setup:
            self.session["mean_task_setup_s"] = sum(self.setup) / len(self.setup)
        if not self.quiet:
            self.manifest.write(self.records, self.session)


def _same_text(path: Path, text: str) -> bool:
    try:
        return path.read_text(encoding="utf-8") == text
    except (OSError, UnicodeDecodeError):
        return False



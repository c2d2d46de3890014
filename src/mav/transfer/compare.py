"""Kinematic beside 6-DoF: one individual's epochs flown in both models, paired (docs/model.md §13.7).

The data flow: the epoch set (the run's validation set, or fresh epochs from a seed, exactly as
``mav evaluate``) -> one kernel call for the kinematic model (``simulate``) -> each epoch flown in
the 6-DoF model (``fly_epoch``, same start position, heading and target), in this process or in
worker processes (``mav.transfer.worker``) -> the paired summary (Wilson intervals, McNemar's exact
test, endings, miss distance, time to hit, tracking error).

Each 6-DoF epoch is a pure function of (individual, plan, its start): the results are the same
whatever the number of workers, and in whatever order they finish.
"""

from __future__ import annotations

import contextlib
import inspect
import io
import json
import math
import os
import queue
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import ValidationError

from mav.shared import kernel as K
from mav.shared.errors import MavError, one_line, validation_line
from mav.shared.evaluate import evaluation_starts, validation_starts
from mav.shared.individual import Individual, load_individual
from mav.shared.scenarios.base import Frozen, Scenario, SingleMavScenario
from mav.shared.simulate import Starts, simulate
from mav.shared.stats import wilson_interval
from mav.transfer.config import FdmConfig, Units
from mav.transfer.epoch import ENDINGS, fly_epoch, start_forward
from mav.transfer.fdm import Flight, TransferError
from mav.transfer.team import OUTCOMES, fly_team_epoch, matched_units

Frame = Literal["banked", "level", "network"]
_FLY_DEFAULTS = inspect.signature(fly_epoch).parameters
DEFAULT_FRAME: str = _FLY_DEFAULTS["frame"].default
"""``fly_epoch``'s command frame when the plan names none."""
DEFAULT_SENSE_FRAME: str = _FLY_DEFAULTS["sense_frame"].default
"""``fly_epoch``'s sensor frame when the plan names none."""


class Plan(Frozen):
    """How the 6-DoF epochs of one individual are flown: what a worker process is handed (JSON)."""

    file: str
    """The individual file."""
    units: Units = Units()
    """Metres per GU and seconds per step (docs/model.md §13.3)."""
    fdm: FdmConfig = FdmConfig()
    """The JSBSim model; its ``cruise_mps`` is the kinematic speed in these units (``make_plan``)."""
    mapping: Literal["autopilot", "rates"] = "autopilot"
    """From the network's outputs to the aircraft (docs/model.md §13.4)."""
    frame: Frame = DEFAULT_FRAME
    """The frame the rotation outputs turn (docs/model.md §13.4)."""
    sense_frame: Frame = DEFAULT_SENSE_FRAME
    """The frame the sensors read (docs/model.md §13.5)."""


def check_flyable(ind: Individual, path: Path | str) -> None:
    """A MavError unless the 6-DoF model flies this individual's scenario: the static or the evasive
    target (``fly_epoch``, docs/model.md §13.5) or the team (``fly_team_epoch``, §13.6), without a city."""
    sc = ind.experiment.scenario
    if sc.world.city is not None:
        raise MavError(f"{path}: mav transfer flies the static, evasive and team scenarios without a city only "
                       f"(docs/model.md §13.5-§13.6), not the {sc.describe()}")


def make_plan(ind: Individual, file: Path | str, *, gu_m: float | None = None, dt_s: float | None = None,
              aircraft: Path | None = None, mapping: str = "autopilot", frame: str | None = None,
              sense_frame: str | None = None) -> Plan:
    """The plan for ``ind``: units (defaults of ``Units``), the airframe (mav_wing, or the JSBSim
    model at ``aircraft``: its XML file or its folder) trimmed at the kinematic speed in those
    units; one-line MavErrors for impossible values, checked by trimming once."""
    for name, v in (("--gu-m", gu_m), ("--dt-s", dt_s)):
        if v is not None and not math.isfinite(v):
            raise MavError(f"{name} must be a finite number, not {v}")
    try:
        if gu_m is None and (dt_s is None or dt_s > 0):  # the kinematic speed at cruise: 1 m a GU, the team 2 m
            gu_m = matched_units(ind.experiment.scenario, dt_s=Units().dt_s if dt_s is None else dt_s).gu_m
        units = Units(**{k: v for k, v in (("gu_m", gu_m), ("dt_s", dt_s)) if v is not None})
    except ValidationError as e:
        raise MavError(validation_line(e, name_loc=lambda loc: "--" + "-".join(loc).replace("_", "-"))) from None
    speed = units.speed_mps(ind.experiment.scenario.speed_gu_per_step)
    where = {} if aircraft is None else _aircraft_fields(aircraft)
    try:
        fdm = FdmConfig(cruise_mps=speed, **where)
    except ValidationError as e:
        raise MavError(f"the kinematic speed in these units, {speed:g} m/s "
                       f"({ind.experiment.scenario.speed_gu_per_step:g} GU a step x {units.gu_m:g} m / "
                       f"{units.dt_s:g} s), is not a flight speed: {validation_line(e)}") from None
    if units.dt_s < fdm.fdm_dt_s:
        raise MavError(f"--dt-s {units.dt_s:g} is shorter than one JSBSim step ({fdm.fdm_dt_s:.4g} s)")
    plan = Plan(file=str(Path(file).resolve()), units=units, fdm=fdm, mapping=mapping,
                **{k: v for k, v in (("frame", frame), ("sense_frame", sense_frame)) if v is not None})
    return plan


def _aircraft_fields(path: Path) -> dict:
    """``FdmConfig.aircraft`` and ``model`` of a JSBSim model given as ``<folder>/<name>/<name>.xml``
    or as its folder ``<folder>/<name>``."""
    if path.is_dir():
        return {"aircraft": str(path.resolve().parent), "model": path.name}
    if not path.exists():
        raise TransferError(f"--aircraft {path}: no such file or folder (a JSBSim model is "
                            "<folder>/<name>/<name>.xml)")
    if path.suffix != ".xml" or path.parent.name != path.stem:
        raise TransferError(f"--aircraft {path}: a JSBSim model is <folder>/<name>/<name>.xml "
                            "(the file, or its folder <folder>/<name>)")
    return {"aircraft": str(path.resolve().parent.parent), "model": path.stem}


def _jsbsim_chatter():
    """JSBSim's console lines dropped where Python's ``sys.stdout`` is not a file (typer's
    ``CliRunner``, a notebook): ``Flight`` silences its file descriptors, but there JSBSim writes
    its start-up banner to ``sys.stdout`` itself, into the command's JSON."""
    return contextlib.redirect_stdout(io.StringIO())


def preflight(plan: Plan, starts: Starts) -> None:
    """Load and trim the airframe once, at the first epoch's start: a bad aircraft file or a speed
    it cannot fly is one line before any epoch is flown or any worker started."""
    with _jsbsim_chatter():
        Flight(starts.mav_pos[0, 0], start_forward(starts.mav_azimuth_rad[0, 0]), config=plan.fdm, units=plan.units)


def epoch_set(ind: Individual, *, epochs: int | None, seed: int | None) -> tuple[Starts, str, int | None]:
    """The epochs ``mav evaluate`` measures: the run's validation set when ``epochs`` and ``seed``
    are None, else ``epochs`` (default: the validation set's size) fresh ones from ``seed`` (0)."""
    exp = ind.experiment
    if epochs is None and seed is None:
        return validation_starts(exp), "validation", None
    s = 0 if seed is None else seed
    return evaluation_starts(exp, epochs=exp.validation_epochs if epochs is None else epochs, seed=s), "fresh", s


@dataclass(frozen=True)
class EpochRow:
    """One epoch in one model: how it ended, moves made, distance to the target at the end (GU),
    time flown (s) and, in 6-DoF, the autopilot's mean turn-rate error (deg/s; None kinematically)."""

    index: int
    ending: str
    steps: int
    d_end_gu: float
    time_s: float
    tracking_error_deg_s: float | None = None
    cpu_s: float = 0.0
    """Process time the epoch took (6-DoF only): for the speed figure, not a result."""
    mav_endings: tuple[str, ...] | None = None
    """A team epoch: each MAV's ending (``ending`` is then the epoch's outcome, ``steps`` its
    length and ``d_end_gu`` the closest MAV's distance at its end)."""


def nominal(scenario: Scenario) -> Scenario:
    """The scenario without its perturbations (docs/model.md §14): the model both sides of a transfer
    fly, whatever the individual was evolved under (§13.7)."""
    return scenario.nominal() if isinstance(scenario, SingleMavScenario) else scenario


def kinematic_rows(ind: Individual, starts: Starts, dt_s: float) -> list[EpochRow]:
    """The kinematic model on ``starts``: one EpochRow per epoch (E,), from the kernel call
    ``mav evaluate`` makes (``simulate``), so its successes and endings are ``mav evaluate``'s; the
    paper's model, without the perturbations an individual may have been evolved under (``nominal``)."""
    exp = ind.experiment
    result, _ = simulate(ind.genome_array, nominal(exp.scenario), exp.architecture, starts)
    if exp.scenario.kind == "team":
        return [EpochRow(index=e, ending=OUTCOMES[int(result.outcome[0, e])], steps=int(result.length[0, e]),
                         d_end_gu=float(result.d_end[0, e].min()), time_s=int(result.length[0, e]) * dt_s,
                         mav_endings=tuple(K.ENDING_NAMES[int(k)] for k in result.ending[0, e]))
                for e in range(starts.n_epochs)]
    return [EpochRow(index=e, ending=K.ENDING_NAMES[int(result.ending[0, e, 0])], steps=int(result.steps[0, e, 0]),
                     d_end_gu=float(result.d_end[0, e, 0]), time_s=int(result.steps[0, e, 0]) * dt_s)
            for e in range(starts.n_epochs)]


def tasks(starts: Starts) -> list[dict]:
    """Each epoch's start as a worker's task (JSON-ready; floats round-trip exactly): one MAV's
    position and azimuth, or (a team) every MAV's."""
    team = starts.mav_pos.shape[1] > 1
    out = []
    for e in range(starts.n_epochs):
        pos = [[float(v) for v in p] for p in starts.mav_pos[e]]
        az = [float(a) for a in starts.mav_azimuth_rad[e]]
        out.append({"index": e, "mav_pos_gu": pos if team else pos[0], "azimuth_rad": az if team else az[0],
                    "target_gu": [float(v) for v in starts.target_pos[e]],
                    "target_seed": int(starts.target_seed[e])})
    return out


class Flyer:
    """Flies the 6-DoF epochs of one plan in this process (a worker's body)."""

    def __init__(self, plan: Plan) -> None:
        self.plan = plan
        self.ind = load_individual(plan.file)
        check_flyable(self.ind, plan.file)

    def fly(self, task: dict) -> EpochRow:
        """One epoch from its task (``tasks``)."""
        p, exp = self.plan, self.ind.experiment
        t0 = time.process_time()
        if exp.scenario.kind == "team":
            return self._fly_team(task, t0)
        with _jsbsim_chatter():
            r = fly_epoch(self.ind.genome_array, nominal(exp.scenario), exp.architecture, np.array(task["mav_pos_gu"]),
                          task["azimuth_rad"], np.array(task["target_gu"]), units=p.units, fdm=p.fdm,
                          mapping=p.mapping, frame=p.frame, sense_frame=p.sense_frame,
                          target_seed=task["target_seed"] if exp.scenario.kind == "evasive" else None)
        return EpochRow(index=task["index"], ending=r.ending, steps=r.steps, d_end_gu=r.d_end, time_s=r.time_s,
                        tracking_error_deg_s=r.turn_rate_error_deg_s if r.steps > 0 and p.mapping == "autopilot" else None,
                        cpu_s=time.process_time() - t0)

    def _fly_team(self, task: dict, t0: float) -> EpochRow:
        p, exp = self.plan, self.ind.experiment
        with _jsbsim_chatter():
            r = fly_team_epoch(self.ind.genome_array, exp.scenario, exp.architecture, np.array(task["mav_pos_gu"]),
                               np.array(task["azimuth_rad"]), np.array(task["target_gu"]), units=p.units, fdm=p.fdm,
                               mapping=p.mapping, frame=p.frame, sense_frame=p.sense_frame)
        return EpochRow(index=task["index"], ending=r.outcome, steps=r.length, d_end_gu=float(min(r.d_end)),
                        time_s=r.time_s, cpu_s=time.process_time() - t0, mav_endings=tuple(r.endings),
                        tracking_error_deg_s=r.turn_rate_error_deg_s if r.length > 0 and p.mapping == "autopilot"
                        else None)


def default_jobs() -> int:
    """Worker processes by default: the machine's cores (os.cpu_count, as the sweep counts them)."""
    return os.cpu_count() or 1


def fly_all(plan: Plan, work: list[dict], *, jobs: int, on_row: Callable[[EpochRow], None] = lambda r: None
            ) -> list[EpochRow]:
    """Every task flown in 6-DoF, in index order: in this process for ``jobs`` 1, else in
    ``jobs`` worker processes handed epochs one at a time as they finish the last."""
    if jobs <= 1 or len(work) <= 1:
        flyer = Flyer(plan)
        rows = []
        for task in work:
            rows.append(flyer.fly(task))
            on_row(rows[-1])
        return rows
    return sorted(_fly_in_workers(plan, work, min(jobs, len(work)), on_row), key=lambda r: r.index)


def _worker_env() -> dict:
    """The workers import this very mav (the folder it was imported from first on their path)."""
    env = dict(os.environ)
    src = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join([src] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    return env


def _fly_in_workers(plan: Plan, work: list[dict], n: int, on_row) -> Iterable[EpochRow]:
    todo: queue.Queue = queue.Queue()
    for task in work:
        todo.put(task)
    done: queue.Queue = queue.Queue()
    logs = [tempfile.TemporaryFile(mode="w+") for _ in range(n)]  # a worker's stderr: read if it dies
    procs = [subprocess.Popen([sys.executable, "-m", "mav.transfer.worker"], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, stderr=log, text=True, env=_worker_env()) for log in logs]

    def serve(proc: subprocess.Popen, log) -> None:
        try:
            proc.stdin.write(plan.model_dump_json() + "\n")
            while True:
                try:
                    task = todo.get_nowait()
                except queue.Empty:
                    break
                proc.stdin.write(json.dumps(task) + "\n")
                proc.stdin.flush()
                line = proc.stdout.readline()
                if not line:
                    proc.wait()
                    log.seek(0)
                    err = log.read().strip().splitlines()
                    done.put(MavError("a transfer worker stopped: " + (err[-1] if err else _exit_text(proc.returncode))))
                    return
                msg = json.loads(line)
                if "error" in msg:
                    done.put(MavError(msg["error"]))
                    return
                done.put(EpochRow(**msg))
            proc.stdin.close()
            proc.wait()
        except Exception as e:  # a broken pipe (the worker died), a line that is not a row: never a hang
            done.put(MavError(f"a transfer worker failed: {one_line(e)}"))

    threads = [threading.Thread(target=serve, args=pl, daemon=True) for pl in zip(procs, logs, strict=True)]
    for t in threads:
        t.start()
    rows = []
    try:
        while len(rows) < len(work):
            item = done.get()
            if isinstance(item, MavError):
                raise item
            rows.append(item)
            on_row(item)
    finally:
        for p in procs:  # only our own workers, by their handles
            if p.poll() is None:
                p.kill()
            p.wait()
        for log in logs:
            log.close()
    return rows


def _exit_text(code: int) -> str:
    """A process's exit status in words: ``exit 1``, ``killed by SIGKILL``."""
    if code >= 0:
        return f"exit {code}"
    try:
        return f"killed by {signal.Signals(-code).name}"
    except ValueError:
        return f"killed by signal {-code}"


def mcnemar_p(b: int, c: int) -> float:
    """McNemar's exact test: the two-sided binomial p of ``b`` and ``c`` discordant pairs under
    p = 1/2 (1 when there are none), in exact integers (no overflow at any number of epochs)."""
    n = b + c
    if n == 0:
        return 1.0
    term = tail = 1  # C(n, 0)
    for k in range(1, min(b, c) + 1):
        term = term * (n - k + 1) // k  # C(n, k), exactly
        tail += term
    return min(1.0, 2 * tail / (1 << n))


def _stats(values, scale: float = 1.0) -> tuple[float | None, float | None, float | None]:
    """Mean, median and largest of ``values`` times ``scale`` (None for none)."""
    v = np.asarray(list(values), dtype=np.float64) * scale
    return (float(v.mean()), float(np.median(v)), float(v.max())) if v.size else (None, None, None)


def model_summary(rows: list[EpochRow], endings: Iterable[str], gu_m: float, *, tracking: bool = False) -> dict:
    """Success with its Wilson interval, endings, miss distance when the end unit fired (GU and m:
    mean, median and largest; the median of the misses that fired away), time to hit (steps and
    s, mean over hits); with ``tracking``, the autopilot's turn-rate error (deg/s, mean over the
    epochs that flew at least one tick)."""
    n = len(rows)
    hits = [r for r in rows if r.ending == "success"]
    fired = [r.d_end_gu for r in rows if r.ending in ("success", "fired_away")]
    away = [r.d_end_gu for r in rows if r.ending == "fired_away"]
    counts = {k: 0 for k in endings}
    for r in rows:
        counts[r.ending] = counts.get(r.ending, 0) + 1
    miss = dict(zip(("mean_gu", "median_gu", "max_gu"), _stats(fired), strict=True))
    miss |= dict(zip(("mean_m", "median_m", "max_m"), _stats(fired, gu_m), strict=True))
    d = {
        "successes": len(hits),
        "success_rate": len(hits) / n if n else 0.0,
        "ci95": list(wilson_interval(len(hits), n)),
        "endings": counts,
        "miss": {"fired": len(fired), **miss, "fired_away": len(away), "fired_away_median_gu": _stats(away)[1]},
        "time_to_hit": {"steps": _stats(r.steps for r in hits)[0], "s": _stats(r.time_s for r in hits)[0]},
    }
    if rows and rows[0].mav_endings is not None:  # a team: the epochs' outcomes above, the MAVs' endings here
        mav_counts: dict[str, int] = {}
        for r in rows:
            for name in r.mav_endings:
                mav_counts[name] = mav_counts.get(name, 0) + 1
        d["mav_endings"] = mav_counts
    if tracking:
        d["tracking_error_deg_s"] = _stats(r.tracking_error_deg_s for r in rows
                                           if r.tracking_error_deg_s is not None)[0]
    return d


def paired_summary(kin: list[EpochRow], six: list[EpochRow]) -> dict:
    """Per-epoch outcomes side by side: the 2x2 table, the difference of the success rates
    (6-DoF minus kinematic) and McNemar's exact p on the discordant pairs."""
    k = [r.ending == "success" for r in kin]
    s = [r.ending == "success" for r in six]
    both = sum(a and b for a, b in zip(k, s, strict=True))
    kin_only = sum(a and not b for a, b in zip(k, s, strict=True))
    six_only = sum(b and not a for a, b in zip(k, s, strict=True))
    n = len(k)
    return {"both": both, "kinematic_only": kin_only, "six_dof_only": six_only,
            "neither": n - both - kin_only - six_only,
            "difference": (six_only - kin_only) / n if n else 0.0,
            "transfer_ratio": (sum(s) / sum(k)) if sum(k) else None,
            "mcnemar_p": mcnemar_p(kin_only, six_only)}


KINEMATIC_ENDINGS = tuple(n for n in K.ENDING_NAMES if n not in ("still_flying", "crashed"))
"""The kinematic endings of one MAV without a city (``mav evaluate``'s)."""


def transfer(ind: Individual, plan: Plan, starts: Starts, *, jobs: int,
             on_row: Callable[[EpochRow, EpochRow], None] = lambda six, kin: None
             ) -> tuple[dict, list[EpochRow], list[EpochRow]]:
    """Fly ``ind`` on ``starts`` in both models: the report (``mav transfer --json`` but the file
    and epoch-set fields: the models' summaries, the pairing, the timings), the kinematic and the
    6-DoF rows (E,). ``on_row(six, kin)`` after each 6-DoF epoch, as it finishes."""
    t0 = time.perf_counter()
    kin = kinematic_rows(ind, starts, plan.units.dt_s)
    t_kin = time.perf_counter() - t0
    six = fly_all(plan, tasks(starts), jobs=jobs, on_row=lambda r: on_row(r, kin[r.index]))
    t_six = time.perf_counter() - t0 - t_kin
    cpu = sum(r.cpu_s for r in six)
    gu_m = plan.units.gu_m
    team = ind.experiment.scenario.kind == "team"
    endings_kin, endings_six = (OUTCOMES, OUTCOMES) if team else (KINEMATIC_ENDINGS, ENDINGS)
    report = {
        "six_dof_model": {"aircraft": plan.fdm.aircraft, "model": plan.fdm.model, "cruise_mps": plan.fdm.cruise_mps,
                          "gu_m": gu_m, "dt_s": plan.units.dt_s, "mapping": plan.mapping, "frame": plan.frame,
                          "sense_frame": plan.sense_frame},
        "kinematic": model_summary(kin, endings_kin, gu_m),
        "six_dof": model_summary(six, endings_six, gu_m, tracking=True),
        "paired": paired_summary(kin, six),
        "timing": {"jobs": jobs, "kinematic_s": t_kin, "six_dof_s": t_six,
                   "six_dof_epochs_per_s": len(six) / t_six if t_six > 0 else None,
                   "six_dof_epochs_per_cpu_s": len(six) / cpu if cpu > 0 else None},
    }
    return report, kin, six


CSV_COLUMNS = ("epoch", "kinematic_ending", "kinematic_steps", "kinematic_d_end_gu", "six_dof_ending",
               "six_dof_steps", "six_dof_d_end_gu", "six_dof_time_s", "tracking_error_deg_s")


def csv_text(kin: list[EpochRow], six: list[EpochRow]) -> str:
    """One row per epoch (``CSV_COLUMNS``); floats as Python writes them (they read back exactly)."""
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for a, b in zip(kin, six, strict=True):
        err = "" if b.tracking_error_deg_s is None else repr(b.tracking_error_deg_s)
        w.writerow([a.index, a.ending, a.steps, repr(a.d_end_gu), b.ending, b.steps, repr(b.d_end_gu),
                    repr(b.time_s), err])
    return buf.getvalue()


def row_dict(row: EpochRow) -> dict:
    """An EpochRow as a worker's JSON line."""
    return asdict(row)


__all__ = ["CSV_COLUMNS", "ENDINGS", "EpochRow", "Flyer", "Plan", "check_flyable", "csv_text", "default_jobs",
           "epoch_set", "fly_all", "kinematic_rows", "KINEMATIC_ENDINGS", "make_plan", "mcnemar_p", "model_summary",
           "paired_summary", "preflight", "tasks", "transfer"]

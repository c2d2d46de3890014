"""`mav transfer`: an individual flown in the kinematic model and in the 6-DoF flight model, epoch by
epoch, side by side (docs/model.md §13.7). A thin typer command over ``mav.transfer.compare``."""

from __future__ import annotations

import json
import math
import sys
import time
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Column

from mav.shared.config import MAX_VALIDATION_EPOCHS
from mav.shared.errors import MavError
from mav.shared.files import atomic_write_text
from mav.shared.outputs import run_dir_around
from mav.transfer.compare import DEFAULT_FRAME, DEFAULT_SENSE_FRAME

console = Console(stderr=True, soft_wrap=True)
out_console = Console(soft_wrap=True)
PLAIN_PROGRESS_SECONDS = 5.0
"""Without a terminal, a plain progress line at most this often (and after the last epoch)."""
MAX_JOBS = 256


class MappingChoice(StrEnum):
    """From the network's outputs to the aircraft (docs/model.md §13.4)."""

    autopilot = "autopilot"
    rates = "rates"


class FrameChoice(StrEnum):
    """The frames of docs/model.md §13.4-§13.5."""

    banked = "banked"
    level = "level"
    network = "network"


SIX = "6-DoF model"


def transfer_command(
    file: Annotated[Path, typer.Argument(metavar="FILE", help="An individual file (champion.json) or a run directory.")],
    epochs: Annotated[int | None, typer.Option(metavar="N", help="Fresh epochs to fly (default: the run's validation set).")] = None,
    seed: Annotated[int | None, typer.Option(metavar="S", help="Seed of the fresh epochs (default 0).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
    csv_path: Annotated[Path | None, typer.Option("--csv", metavar="PATH", help="Write one row per epoch to this CSV file (both models).")] = None,
    aircraft: Annotated[Path | None, typer.Option(metavar="PATH", help="A JSBSim model to fly instead of mav_wing: <folder>/<name>/<name>.xml or its folder.", rich_help_panel=SIX)] = None,
    gu_m: Annotated[float | None, typer.Option("--gu-m", metavar="X", help="Metres per GU (default: the kinematic speed at 10 m/s: 1 for the static target, 2 for the team).", rich_help_panel=SIX)] = None,
    dt_s: Annotated[float | None, typer.Option("--dt-s", metavar="Y", help="Seconds per kinematic step (0.2: 2 GU a step is 10 m/s).", rich_help_panel=SIX)] = None,
    mapping: Annotated[MappingChoice, typer.Option(help="autopilot: turn rate and climb to the autopilot; rates: body rates (a diagnostic).", rich_help_panel=SIX)] = MappingChoice.autopilot,
    frame: Annotated[FrameChoice | None, typer.Option(help=f"The frame the rotation outputs turn (docs/model.md §13.4; default {DEFAULT_FRAME}).", rich_help_panel=SIX)] = None,
    sense_frame: Annotated[FrameChoice | None, typer.Option(help=f"The frame the sensors read (docs/model.md §13.5; default {DEFAULT_SENSE_FRAME}).", rich_help_panel=SIX)] = None,
    jobs: Annotated[int | None, typer.Option(metavar="N", help="6-DoF worker processes (default: the cores); the results do not depend on it.")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar or progress lines.")] = False,
) -> None:
    """Fly an individual in the kinematic and the 6-DoF flight model on the same epochs and compare."""
    from mav.shared.evaluate import load_measured
    from mav.transfer import compare as C

    if epochs is not None and not 1 <= epochs <= MAX_VALIDATION_EPOCHS:
        raise MavError(f"--epochs must be between 1 and {MAX_VALIDATION_EPOCHS:,}")
    if seed is not None and seed < 0:
        raise MavError("--seed must be 0 or more")
    if jobs is not None and not 1 <= jobs <= MAX_JOBS:
        raise MavError(f"--jobs must be between 1 and {MAX_JOBS}")
    if csv_path is not None and csv_path.is_dir():
        raise MavError(f"--csv {csv_path}: is a directory, not a file")
    if csv_path is not None and not csv_path.parent.is_dir():
        raise MavError(f"--csv {csv_path}: folder {csv_path.parent} does not exist")
    if csv_path is not None and (run := run_dir_around(csv_path)) is not None:
        raise MavError(f"--csv {csv_path}: inside the run directory {run}; write the table elsewhere")
    path, ind = load_measured(file, epochs)
    C.check_flyable(ind, path)
    plan = C.make_plan(ind, path, gu_m=gu_m, dt_s=dt_s, aircraft=aircraft, mapping=mapping.value,
                       frame=None if frame is None else frame.value,
                       sense_frame=None if sense_frame is None else sense_frame.value)
    starts, epoch_set, used_seed = C.epoch_set(ind, epochs=epochs, seed=seed)
    C.preflight(plan, starts)
    n_jobs = min(jobs or C.default_jobs(), starts.n_epochs)
    exp = ind.experiment
    if not quiet:
        console.print(f"mav transfer: {path}, {exp.scenario.describe()}, {exp.architecture.describe()}, "
                      f"{starts.n_epochs} epochs, {n_jobs} job{'s' if n_jobs > 1 else ''}", markup=False,
                      highlight=False)
    try:
        report, kin, six = _run(C, ind, plan, starts, n_jobs, quiet)
    except KeyboardInterrupt:  # the workers are stopped (compare.fly_all); nothing was written
        console.print("mav transfer: stopped", highlight=False)
        raise typer.Exit(130) from None
    d = {"file": str(path), "scenario": exp.scenario.kind, "architecture": exp.architecture.number,
         "epoch_set": epoch_set, "seed": used_seed, "epochs": starts.n_epochs, **report}
    if csv_path is not None:
        atomic_write_text(csv_path, C.csv_text(kin, six))
    if json_out:
        sys.stdout.write(json.dumps(d) + "\n")
        return
    _print(d, path, exp)


def _run(C, ind, plan, starts, n_jobs: int, quiet: bool):
    """``compare.transfer`` with a progress bar (a plain line every few seconds without a terminal)."""
    total = starts.n_epochs
    plain = not quiet and not console.is_terminal
    state = {"done": 0, "six": 0, "kin": 0, "last": time.perf_counter(), "t0": time.perf_counter()}
    with Progress(TextColumn("epoch {task.completed}/{task.total}"), BarColumn(bar_width=16),
                  TimeRemainingColumn(table_column=Column(min_width=7, no_wrap=True)),
                  TextColumn("hits: kinematic {task.fields[kin]}, 6-DoF {task.fields[six]}"),
                  TextColumn("{task.fields[rate]}", table_column=Column(no_wrap=True)),
                  console=console, disable=quiet or plain, refresh_per_second=4) as bar:
        task = bar.add_task("transfer", total=total, kin="-", six="-", rate="-")

        def on_row(six, kin) -> None:
            state["done"] += 1
            state["six"] += six.ending == "success"
            state["kin"] += kin.ending == "success"
            now = time.perf_counter()
            rate = state["done"] / max(now - state["t0"], 1e-9)
            fields = dict(kin=f"{state['kin']}/{state['done']}", six=f"{state['six']}/{state['done']}",
                          rate=f"{rate:.2f} epochs/s")
            bar.update(task, completed=state["done"], **fields)
            if plain and (now - state["last"] >= PLAIN_PROGRESS_SECONDS or state["done"] == total):
                state["last"] = now
                left = round((total - state["done"]) / rate) if rate > 0 else 0
                console.print(f"epoch {state['done']}/{total}  hits: kinematic {fields['kin']}, 6-DoF "
                              f"{fields['six']}  {fields['rate']}  {left // 60}:{left % 60:02d} left",
                              highlight=False, markup=False)

        return C.transfer(ind, plan, starts, jobs=n_jobs, on_row=on_row)


def _pct(rate: float, ci) -> str:
    return f"{100 * rate:.1f}% ({100 * ci[0]:.1f}-{100 * ci[1]:.1f}%)"


def _num(v, fmt: str = ".1f", unit: str = "") -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:{fmt}}{unit}"


def _print(d: dict, path: Path, exp) -> None:
    k, s, p, m = d["kinematic"], d["six_dof"], d["paired"], d["six_dof_model"]
    where = "the run's validation set" if d["epoch_set"] == "validation" else f"seed {d['seed']}"
    lines = [
        f"{path}: {exp.scenario.describe()}, {exp.architecture.describe()}",
        f"epochs: {d['epochs']} ({where})",
        f"6-DoF: {m['model']} at {m['cruise_mps']:g} m/s, 1 GU = {m['gu_m']:g} m, {m['dt_s']:g} s a step, "
        f"{m['mapping']} mapping (frame {m['frame']}, sensors {m['sense_frame']})",
        f"{'':24}{'kinematic':<30}6-DoF",
        f"{'success (95% CI)':24}{_pct(k['success_rate'], k['ci95']):<30}{_pct(s['success_rate'], s['ci95'])}",
    ]
    for name in s["endings"]:
        kv = k["endings"].get(name)
        lines.append(f"  {name.replace('_', ' '):22}{'-' if kv is None else kv:<30}{s['endings'][name]}")
    team = "mav_endings" in s
    if team:  # the epochs' outcomes above; the MAVs' endings here
        lines.append("MAV endings")
        for name in dict.fromkeys([*k["mav_endings"], *s["mav_endings"]]):
            lines.append(f"  {name.replace('_', ' '):22}{k['mav_endings'].get(name, 0):<30}"
                         f"{s['mav_endings'].get(name, 0)}")

    def miss(x):
        mm = x["miss"]
        if team or not mm["fired"]:  # a team epoch's distance is its closest MAV's, not one shot's
            return "-"
        return f"{mm['median_gu']:.1f} GU ({mm['median_m']:.1f} m), {mm['fired']} fired"

    def hit_time(x):
        t = x["time_to_hit"]
        return "-" if t["steps"] is None else f"{t['steps']:.1f} steps ({t['s']:.1f} s)"

    lines += [
        f"{'miss when fired (med.)':24}{miss(k):<30}{miss(s)}",
        f"{'time to hit':24}{hit_time(k):<30}{hit_time(s)}",
        f"{'turn-rate error':24}{'-':<30}{_num(s.get('tracking_error_deg_s'), '.2f', ' deg/s')}",
        f"paired: both {p['both']}, kinematic only {p['kinematic_only']}, 6-DoF only {p['six_dof_only']}, "
        f"neither {p['neither']}; difference {100 * p['difference']:+.1f} points, McNemar p {p['mcnemar_p']:.3g}; "
        f"transfer ratio {_num(p['transfer_ratio'], '.2f')}",
    ]
    t = d["timing"]
    lines.append(f"6-DoF: {d['epochs']} epochs in {t['six_dof_s']:.1f} s on {t['jobs']} job"
                 f"{'s' if t['jobs'] > 1 else ''} ({_num(t['six_dof_epochs_per_s'], '.2f')} epochs/s; "
                 f"{_num(t['six_dof_epochs_per_cpu_s'], '.2f')} per CPU-second)")
    for line in lines:
        out_console.print(line, markup=False, highlight=False)


def register(app: typer.Typer) -> None:
    """Add `mav transfer` to the root app."""
    app.command("transfer")(transfer_command)

"""`mav evolve`, `mav evaluate`, `mav bench`: thin typer commands over the library."""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable
from enum import Enum, StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Column

from mav.evolver.experiment_options import build_experiment, read_config_file
from mav.evolver.observers import Progress as GenProgress
from mav.evolver.run import default_run_dir, evolve, resume_point
from mav.evolver.stop import StopFlag
from mav.shared.config import (
    MAX_VALIDATION_EPOCHS,
    OPTIMIZERS,
    SCENARIO_KINDS,
    Experiment,
    check_memory,
)
from mav.shared.errors import MavError
from mav.shared.outputs import FORCE_HELP, check_replace
from mav.shared.rundir import CHAMPION
from mav.shared.rundir.config import load_run_config, same_run
from mav.shared.rundir.state import check_new
from mav.shared.scenarios.base import TRANSFER_PERTURBATIONS
from mav.shared.warm import CompileNotice

console = Console(stderr=True, soft_wrap=True)  # log lines never break mid-path


def notice(line: str) -> None:
    """A line about a wait (the kernel's compile, ``mav.shared.waits``), on stderr unless quiet."""
    if NOTICE.enabled:
        console.print(line, highlight=False, markup=False)


NOTICE = CompileNotice(notice)
"""Says on stderr when the kernel compiles (``mav.cli.main`` listens with it for every command);
``NOTICE.enabled = False`` (``--quiet``) silences it and the lines of long waits."""
out_console = Console(soft_wrap=True)


def set_threads(threads: int | None) -> None:
    """Numba worker threads (default: all cores)."""
    if threads is None:
        return
    import numba

    if not 1 <= threads <= numba.config.NUMBA_NUM_THREADS:
        raise MavError(f"--threads must be between 1 and {numba.config.NUMBA_NUM_THREADS}")
    numba.set_num_threads(threads)


ScenarioChoice = StrEnum("ScenarioChoice", {k: k for k in SCENARIO_KINDS})
"""The scenarios of docs/model.md §6, as ``--scenario`` choices."""


class InputChoice(StrEnum):
    """Sensor encodings of docs/model.md §3."""

    discrete = "discrete"
    continuous = "continuous"


ARCH, SCEN, GA_PANEL, RUN, OUTPUT = "Architecture", "Scenario", "Optimiser", "Run", "Output"


OptimizerChoice = StrEnum("OptimizerChoice", {k.replace("-", "_"): k for k in sorted(
    OPTIMIZERS, key=lambda name: name != Experiment.model_fields["optimizer"].default.name)})
"""The optimisers of the registry (docs/model.md §7), the default first, as ``--optimizer`` choices."""


def _seconds(text: str | None) -> float | str | None:
    """``--checkpoint-seconds``: a positive number of seconds or ``never``."""
    if text is None or text == "never":
        return text
    try:
        return float(text)
    except ValueError:
        raise MavError(f"--checkpoint-seconds: expected a number of seconds or never, not {text!r}") from None


def _value(choice: Enum | None) -> str | None:
    return None if choice is None else choice.value


def evolve_command(
    arch: Annotated[int | None, typer.Option(metavar="N", help="Architecture number 1-24 (docs/model.md §4.1); default 5.", rich_help_panel=ARCH)] = None,
    pitch: Annotated[bool | None, typer.Option("--pitch/--no-pitch", help="Factor: pitch output.", rich_help_panel=ARCH)] = None,
    roll: Annotated[bool | None, typer.Option("--roll/--no-roll", help="Factor: roll output.", rich_help_panel=ARCH)] = None,
    hidden: Annotated[bool | None, typer.Option("--hidden/--no-hidden", help="Factor: hidden layer of 10.", rich_help_panel=ARCH)] = None,
    memory: Annotated[bool | None, typer.Option("--memory/--no-memory", help="Factor: Jordan/Elman memory.", rich_help_panel=ARCH)] = None,
    input: Annotated[InputChoice | None, typer.Option("--input", help="Factor: sensor encoding (docs/model.md §3).", rich_help_panel=ARCH)] = None,
    scenario: Annotated[ScenarioChoice | None, typer.Option(help="The task (docs/model.md §6); default static.", rich_help_panel=SCEN)] = None,
    target_speed: Annotated[float | None, typer.Option(metavar="FRACTION", help="Evasive only: target speed as a fraction of the MAV's (0.2).", rich_help_panel=SCEN)] = None,
    city: Annotated[bool, typer.Option("--city", help="Fly in a generated city with range sensors (docs/model.md §11); \\[scenario.world.city] in --config sets every field.", rich_help_panel=SCEN)] = False,
    city_file: Annotated[str | None, typer.Option(metavar="FILE|NAME", help="A city layout file (JSON boxes), or business_quarter, the shipped one (docs/model.md §11).", rich_help_panel=SCEN)] = None,
    city_seed: Annotated[int | None, typer.Option(metavar="S", help="Seed of the generated city (0).", rich_help_panel=SCEN)] = None,
    city_density: Annotated[float | None, typer.Option(metavar="P", help="Chance that a lot of the generated city holds a building (0.6).", rich_help_panel=SCEN)] = None,
    perturbed: Annotated[bool, typer.Option("--perturbed", help="Static and evasive: every perturbation on (sensor noise, rotation lag, per-epoch turn rate and speed, wind) at the transfer study's sizes (docs/model.md §14); the perturb_* fields in --config set each.", rich_help_panel=SCEN)] = False,
    optimizer: Annotated[OptimizerChoice | None, typer.Option(help="The optimiser: CMA-ES (default), OpenAI-ES, or the paper's GA; settings in --config's \\[optimizer].", rich_help_panel=GA_PANEL)] = None,
    population: Annotated[int | None, typer.Option(metavar="N", help="GA or CMA-ES population (default 30).", rich_help_panel=GA_PANEL)] = None,
    parents: Annotated[int | None, typer.Option(metavar="N", help="GA only: parents (default 5).", rich_help_panel=GA_PANEL)] = None,
    offspring: Annotated[int | None, typer.Option(metavar="N", help="GA only: offspring per parent (default 5).", rich_help_panel=GA_PANEL)] = None,
    immigrants: Annotated[int | None, typer.Option(metavar="N", help="GA only: random immigrants per generation (default 5).", rich_help_panel=GA_PANEL)] = None,
    mutation_probability: Annotated[float | None, typer.Option(metavar="P", help="GA only: per-gene mutation chance (0.1).", rich_help_panel=GA_PANEL)] = None,
    mutation_range: Annotated[float | None, typer.Option(metavar="X", help="GA only: mutation half-width (0.05).", rich_help_panel=GA_PANEL)] = None,
    init_range: Annotated[float | None, typer.Option(metavar="X", help="GA or OpenAI-ES: initial gene half-width (GA 10, OpenAI-ES 0).", rich_help_panel=GA_PANEL)] = None,
    generations: Annotated[int | None, typer.Option(metavar="N", help="Generations to run (default 300).", rich_help_panel=RUN)] = None,
    seed: Annotated[int | None, typer.Option(metavar="S", help="Evolutionary seed (default 0).", rich_help_panel=RUN)] = None,
    epochs: Annotated[int | None, typer.Option(metavar="N", help="Epochs per individual per generation (default 4).", rich_help_panel=RUN)] = None,
    validation_epochs: Annotated[int | None, typer.Option(metavar="N", help="Validation set size (200).", rich_help_panel=RUN)] = None,
    validate_every: Annotated[int | None, typer.Option(metavar="N", help="Validate every N generations (25).", rich_help_panel=RUN)] = None,
    checkpoint_every: Annotated[int | None, typer.Option(metavar="N", help="Checkpoint every N generations (50).", rich_help_panel=RUN)] = None,
    checkpoint_seconds: Annotated[str | None, typer.Option(metavar="S|never", help="... or every S seconds (60); never: by generations only.", rich_help_panel=RUN)] = None,
    config: Annotated[Path | None, typer.Option(metavar="FILE.toml", help="TOML file with a whole experiment.", rich_help_panel=RUN)] = None,
    out: Annotated[Path | None, typer.Option(metavar="DIR", help="Run directory (default runs/<scenario>-arch<N>-seed<S>; -2, -3, ... appended when it is used).", rich_help_panel=OUTPUT)] = None,
    resume: Annotated[Path | None, typer.Option(metavar="DIR", help="Continue the run in this directory.", rich_help_panel=RUN)] = None,
    threads: Annotated[int | None, typer.Option(metavar="N", help="Kernel threads (default: all cores).", rich_help_panel=RUN)] = None,
    rrd: Annotated[Path | None, typer.Option(metavar="FILE.rrd", help="Also log fitness curves to this Rerun .rrd file (not inside a run directory; an existing file is replaced only if it is a Rerun recording, or with --force).", rich_help_panel=OUTPUT)] = None,
    force: Annotated[bool, typer.Option("--force", help=FORCE_HELP, rich_help_panel=OUTPUT)] = False,
    quiet: Annotated[bool, typer.Option("--quiet", help="No progress bar or progress lines.", rich_help_panel=OUTPUT)] = False,
) -> None:
    """Evolve controllers (docs/model.md §7) and save the champion as a self-describing JSON file."""
    set_threads(threads)
    if quiet:
        NOTICE.enabled = False
    overrides = dict(
        arch_factors={"pitch": pitch, "roll": roll, "hidden": hidden, "memory": memory, "input": _value(input)},
        scenario={"kind": _value(scenario), "target_speed_fraction": target_speed,
                  **(TRANSFER_PERTURBATIONS if perturbed else {})},
        optimizer={"name": _value(optimizer), "population": population, "parents": parents,
                   "offspring_per_parent": offspring, "immigrants": immigrants,
                   "mutation_probability": mutation_probability, "mutation_range": mutation_range,
                   "init_range": init_range},
        city={"on": True if city else None, "file": city_file, "seed": city_seed, "density": city_density},
        generations=generations, seed=seed, epochs=epochs, validation_epochs=validation_epochs,
        validate_every=validate_every, checkpoint_every_generations=checkpoint_every,
        checkpoint_every_seconds=_seconds(checkpoint_seconds),
        given={k: flag for k, flag, v in (
            ("target_speed_fraction", "--target-speed", target_speed), ("population", "--population", population),
            (next(iter(TRANSFER_PERTURBATIONS)), "--perturbed", True if perturbed else None),
            ("parents", "--parents", parents), ("offspring_per_parent", "--offspring", offspring),
            ("immigrants", "--immigrants", immigrants),
            ("mutation_probability", "--mutation-probability", mutation_probability),
            ("mutation_range", "--mutation-range", mutation_range), ("init_range", "--init-range", init_range),
        ) if v is not None} or None,
    )
    if resume is not None:
        if config is not None or out is not None or arch is not None:
            raise MavError("--resume continues a run as configured: it takes no --config, --out or --arch")
        base = load_run_config(resume).model_dump(mode="json")
        exp = build_experiment(base, generations=generations)
        if not same_run(exp, build_experiment(base, **overrides)):
            raise MavError("--resume changes nothing but --generations (the run's configuration is fixed)")
        run_dir = resume
        _check_rrd(rrd, run_dir, force)
        done = resume_point(run_dir, exp)  # damaged files, a shrinking --generations, a held lock
        if done >= exp.generations:
            console.print(f"{run_dir} is finished ({done} generations). To extend it: "
                          f"mav evolve --resume {run_dir} --generations N, with N above {done}", markup=False)
            return
        if done == 0:
            console.print(f"{run_dir} has no checkpoint yet: the run starts again from generation 0", markup=False)
    else:
        base = read_config_file(config) if config is not None else None
        exp = build_experiment(base, arch=arch, **overrides)
        check_memory(exp)
        for name in exp.unused_readings:  # allowed, but it may not be what was meant
            console.print(f"warning: {name} does not affect {exp.architecture.input} input (docs/model.md "
                          f"§10.8): this run flies as with its default", markup=False, highlight=False)
        run_dir = out if out is not None else default_run_dir(exp)
        _check_rrd(rrd, run_dir, force)
        check_new(run_dir)
    flag = StopFlag()
    flag.install()
    rr_log = None
    if rrd is not None:
        from mav.evolver.rerun_log import FitnessLog

        rr_log = FitnessLog(rrd, exp)
    console.print(f"[bold]mav evolve[/]: {escape(exp.scenario.describe())}, {exp.architecture.describe()}, "
                  f"optimiser {exp.optimizer.name}, seed {exp.seed}, {exp.generations} generations")
    t0 = time.perf_counter()
    plain = not quiet and not console.is_terminal  # a log file, nohup, CI: plain lines instead of a bar
    with _progress_bar(exp.generations, quiet or plain) as bar:
        task = bar.add_task("evolve", total=exp.generations, best="-", succ="-", champ="-", rate="-")
        rates = _Rates(lambda: NOTICE.compiled_s)
        last_line = [time.perf_counter()]
        shown_stage = [-1]

        def on_progress(p: GenProgress) -> None:
            rates.add(p)
            if not quiet and p.stages > 1 and p.stage != shown_stage[0]:  # say when a stage starts
                shown_stage[0] = p.stage
                name = p.stage_label if p.stage_label.startswith("stage") else f"stage {p.stage} ({p.stage_label})"
                console.print(f"{name}, {p.stage + 1} of {p.stages}, from generation {p.generation}",
                              soft_wrap=True, highlight=False, markup=False)  # a label is the user's text
            champ = "-" if p.champion_success_rate is None else f"{100 * p.champion_success_rate:.1f}%"
            fields = dict(best=f"{p.best_fitness:.1f}", succ=f"{p.best_successes}/{exp.epochs}", champ=champ,
                          rate=rates.text())
            bar.update(task, completed=p.generation + 1, **fields)
            now = time.perf_counter()
            last = p.generation + 1 >= exp.generations
            if plain and (now - last_line[0] >= PLAIN_PROGRESS_SECONDS or last):
                last_line[0] = now
                left = rates.seconds_left(exp.generations - p.generation - 1)
                console.print(f"gen {p.generation + 1}/{exp.generations}  best {fields['best']} "
                              f"({fields['succ']} hits)  champion {champ}  {fields['rate']}  {left} left",
                              soft_wrap=True, highlight=False)

        result = evolve(exp, run_dir, resume=resume is not None, on_progress=on_progress, should_stop=flag,
                        observers=[rr_log] if rr_log is not None else [])
    if rr_log is not None:
        rr_log.close()
    _report(result, exp, time.perf_counter() - t0, flag)


class _Rates:
    """Generations/s and agent-steps/s over the last ``WINDOW`` generations, the compiles left out.

    The first generation a process runs (generation 0, or the first after a resume) is not counted:
    it loads the kernel from numba's cache or compiles it. A later generation that compiles a path of
    its own (a city's first validation, a stage's new scenario) counts without the seconds the
    compile took, read from ``compiled_s`` (``CompileNotice.compiled_s``: total compile seconds so far).
    """

    WINDOW = 200

    def __init__(self, compiled_s: Callable[[], float] = lambda: 0.0) -> None:
        self.samples: list[tuple[float, int]] = []
        self._compiled_s = compiled_s
        self._compiled_before = compiled_s()
        self._first = True

    def add(self, p: GenProgress) -> None:
        now = self._compiled_s()
        compiling, self._compiled_before = now - self._compiled_before, now
        if self._first:  # the kernel's load or compile
            self._first = False
            return
        self.samples.append((max(p.generation_s - compiling, 0.0), p.agent_steps))
        self.samples = self.samples[-self.WINDOW:]

    def text(self) -> str:
        if not self.samples:
            return "-"
        secs = sum(s for s, _ in self.samples) or 1e-9
        steps = sum(n for _, n in self.samples)
        return f"{len(self.samples) / secs:.1f} gen/s, {steps / secs / 1e6:.2f}M steps/s"

    def seconds_left(self, generations: int) -> str:
        """The time ``generations`` more generations take at the recent rate, as H:MM:SS."""
        if generations > 0 and not self.samples:
            return "-:--:--"
        secs = sum(s for s, _ in self.samples)
        left = round(generations * secs / max(1, len(self.samples)))
        return f"{left // 3600}:{left // 60 % 60:02d}:{left % 60:02d}"


PLAIN_PROGRESS_SECONDS = 5.0
"""Without a terminal, a plain progress line at most this often (and after the last generation)."""


def _progress_bar(total: int, quiet: bool, bar_console: Console | None = None) -> Progress:
    # the time left comes right after the bar, so that it survives a narrow (80-column) terminal
    return Progress(
        TextColumn("gen {task.completed}/{task.total}"),
        BarColumn(bar_width=16),
        TimeRemainingColumn(table_column=Column(min_width=7, no_wrap=True)),
        TextColumn("best {task.fields[best]} ({task.fields[succ]} hits)"),
        TextColumn("champion {task.fields[champ]}", table_column=Column(no_wrap=True)),
        TextColumn("{task.fields[rate]}", table_column=Column(no_wrap=True, overflow="ellipsis")),
        console=bar_console or console, disable=quiet, refresh_per_second=4,
    )


def _check_rrd(rrd: Path | None, run_dir: Path, force: bool) -> None:
    """``--rrd``: a file in an existing folder, outside this and every run directory, replacing only
    a Rerun recording unless ``force`` (``mav.shared.outputs``); checked before the run directory is made."""
    if rrd is None:
        return
    if rrd.is_dir():
        raise MavError(f"--rrd {rrd}: is a directory, not a file")
    if not rrd.parent.is_dir():
        raise MavError(f"--rrd {rrd}: folder {rrd.parent} does not exist")
    if run_dir.resolve() in rrd.resolve().parents:
        raise MavError(f"--rrd {rrd}: inside the run directory {run_dir}; write the recording elsewhere")
    check_replace(rrd, "rrd", "--rrd", force=force, noun="recording")


def _report(result, exp, secs: float, flag: StopFlag) -> None:
    champ = result.champion
    if result.status == "interrupted":
        console.print(f"[yellow]stopped by {flag.signal_name or 'request'}[/] after "
                      f"{result.generations_done} generations; checkpoint written.")
        console.print(f"continue with: mav evolve --resume {result.run_dir}", markup=False)
    else:
        console.print(f"finished {result.generations_done} generations in {secs:.1f} s")
    if champ is not None:
        v = champ.validation
        console.print(f"champion: generation {champ.generation}, validation success "
                      f"{100 * v.success_rate:.1f}% (95% CI {100 * v.ci95[0]:.1f}-{100 * v.ci95[1]:.1f}%) "
                      f"on {v.epochs} epochs")
    path = result.run_dir / CHAMPION
    for line in (f"champion: {path}", f"  inspect: mav evaluate {path} --epochs 1000",
                 f"  watch:   mav view {path}", f"  record:  mav record {path} -o flight.rrd"):
        out_console.print(line, markup=False)  # a path is the user's text, not markup
    if result.status == "interrupted":
        raise typer.Exit(130)


def evaluate_command(
    file: Annotated[Path, typer.Argument(metavar="FILE", help="An individual file (champion.json) or a run directory.")],
    epochs: Annotated[int | None, typer.Option(metavar="N", help="Fresh epochs to test on (default: the run's validation set).")] = None,
    seed: Annotated[int | None, typer.Option(metavar="S", help="Seed of the fresh epochs (default 0).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
    threads: Annotated[int | None, typer.Option(metavar="N", help="Kernel threads (default: all cores).")] = None,
) -> None:
    """Success rate with its 95% Wilson interval, mean fitness and how the epochs ended."""
    from mav.shared.evaluate import evaluate_individual, load_measured

    set_threads(threads)
    if epochs is not None and not 1 <= epochs <= MAX_VALIDATION_EPOCHS:
        raise MavError(f"--epochs must be between 1 and {MAX_VALIDATION_EPOCHS:,}")
    if seed is not None and seed < 0:
        raise MavError("--seed must be 0 or more")
    path, ind = load_measured(file, epochs)
    ev = evaluate_individual(ind, epochs=epochs, seed=seed)
    d = ev.to_dict()
    d["file"] = str(path)
    d["epoch_set"] = "validation" if epochs is None and seed is None else "fresh"
    if json_out:
        sys.stdout.write(json.dumps(d) + "\n")
        return
    lo, hi = d["ci95"]
    where = "the run's validation set" if d["epoch_set"] == "validation" else f"seed {ev.seed}"
    out_console.print(f"{path}: {ind.experiment.scenario.describe()}, {ind.experiment.architecture.describe()}",
                      markup=False)
    out_console.print(f"epochs: {ev.epochs} ({where})")
    out_console.print(f"success rate: {100 * ev.success_rate:.1f}% (95% CI {100 * lo:.1f}-{100 * hi:.1f}%)")
    if ev.scenario == "team":
        hlo, hhi = d["half_ci95"]
        flo, fhi = d["failure_ci95"]
        out_console.print(f"half-success rate: {100 * d['half_success_rate']:.1f}% (95% CI {100 * hlo:.1f}-{100 * hhi:.1f}%)")
        out_console.print(f"failure rate: {100 * d['failure_rate']:.1f}% (95% CI {100 * flo:.1f}-{100 * fhi:.1f}%)")
    out_console.print(f"mean fitness: {ev.mean_fitness:.2f}")
    unit = "MAV endings" if ev.scenario == "team" else "endings"
    out_console.print(f"{unit}: " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in ev.endings.items()))
    if ev.scenario == "team":
        out_console.print(f"  (one per MAV: {ind.experiment.scenario.team_size} x {ev.epochs} epochs; "
                          "still flying = teammates still flying when the epoch ended)")


def bench_command(
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
    generations: Annotated[int, typer.Option(metavar="N", help="Generations per measurement (200: about 5 minutes in all).")] = 200,
    scenarios: Annotated[str, typer.Option(metavar="LIST", help="Comma-separated scenarios to measure: static, evasive, team, city (the static target in the default city), perturbed (the static target with every perturbation on, docs/model.md §14).")] = "static,evasive,team,city,perturbed",
) -> None:
    """Kernel agent-steps per second (random and evolved controllers, 1 thread and all cores).

    Prints a line per measurement as it goes; the default takes about 5 minutes on 2 cores.
    """
    from mav.evolver.bench import run_bench

    if not 1 <= generations <= 100_000:
        raise MavError("--generations must be between 1 and 100,000")
    kinds = [s.strip() for s in scenarios.split(",") if s.strip()]
    from mav.evolver.bench import BENCH_CASES

    for k in kinds:
        if k not in BENCH_CASES:
            raise MavError(f"unknown scenario {k!r}: choose {', '.join(BENCH_CASES)}")
    report = run_bench(generations=generations, scenarios=kinds, log=None if json_out else console.print)
    if json_out:
        sys.stdout.write(json.dumps(report) + "\n")


def warm_command(
    paths: Annotated[str | None, typer.Option(metavar="LIST", help="Comma-separated paths to compile (default: all; see the list below).")] = None,
    threads: Annotated[int | None, typer.Option(metavar="N", help="Kernel threads (default: all cores).")] = None,
    jobs: Annotated[int | None, typer.Option(metavar="N", help="Compile in N processes side by side: 1 or 2 (default: 2 on a machine of 2 cores or more; about 700 MB each).")] = None,
) -> None:
    """Compile every path of the kernel ahead, for batch jobs, clusters and CI (docs/model.md §12).

    A run compiles the paths it uses the first time it uses them, and numba caches them
    (NUMBA_CACHE_DIR, else __pycache__ beside the sources); `mav warm` pays that wait up front. A
    path already cached loads in well under a second. Two processes compile side by side (one
    MAV's paths and the team's), which halves the wait on a machine of two cores. Paths: single-lanes, team-lanes,
    single-city, team-city, single-record, team-record, single-city-record, team-city-record,
    single, team, env (the default readings; another reading compiles its own lanes path the
    first time it runs).
    """
    from mav.shared.warm import PATHS, warm

    set_threads(threads)
    names = None
    if paths is not None:
        names = [s.strip() for s in paths.split(",") if s.strip()]
        known = [p.name for p in PATHS]
        for n in names:
            if n not in known:
                raise MavError(f"unknown path {n!r}: choose {', '.join(known)}")
    if jobs is None:
        jobs = min(2, os.cpu_count() or 1)
    if jobs not in (1, 2):
        raise MavError(f"--jobs must be 1 or 2 (one MAV's paths and the team's), not {jobs}")
    t = time.perf_counter()
    took = warm(names, log=lambda s: console.print(s, highlight=False, markup=False), jobs=jobs)
    console.print(f"mav warm: {len(took)} path{'' if len(took) == 1 else 's'} ready in {time.perf_counter() - t:.1f} s", highlight=False)


def register(app: typer.Typer) -> None:
    """Add the evolver's commands to the root app."""
    app.command("evolve")(evolve_command)
    app.command("evaluate")(evaluate_command)
    app.command("bench")(bench_command)
    app.command("warm")(warm_command)


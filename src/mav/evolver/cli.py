"""`mav evolve`, `mav evaluate`, `mav bench`: thin typer commands over the library."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

from mav.evolver.experiment_options import build_experiment, read_config_file
from mav.evolver.run import CHAMPION, default_run_dir, evolve, load_run_config, prepare_run_dir
from mav.evolver.run import Progress as GenProgress
from mav.evolver.stop import StopFlag
from mav.shared.errors import MavError

console = Console(stderr=True)
out_console = Console()


def set_threads(threads: int | None) -> None:
    """Numba worker threads (default: all cores)."""
    if threads is None:
        return
    import numba

    if not 1 <= threads <= numba.config.NUMBA_NUM_THREADS:
        raise MavError(f"--threads must be between 1 and {numba.config.NUMBA_NUM_THREADS}")
    numba.set_num_threads(threads)


def evolve_command(
    arch: Annotated[int | None, typer.Option(help="Architecture number 1-24 (SPEC 4.1); default 5.")] = None,
    pitch: Annotated[bool | None, typer.Option("--pitch/--no-pitch", help="Factor: pitch output.")] = None,
    roll: Annotated[bool | None, typer.Option("--roll/--no-roll", help="Factor: roll output.")] = None,
    hidden: Annotated[bool | None, typer.Option("--hidden/--no-hidden", help="Factor: hidden layer of 10.")] = None,
    memory: Annotated[bool | None, typer.Option("--memory/--no-memory", help="Factor: Jordan/Elman memory.")] = None,
    input: Annotated[str | None, typer.Option("--input", help="Factor: discrete or continuous inputs.")] = None,
    scenario: Annotated[str | None, typer.Option(help="static (default), evasive or team (SPEC 6).")] = None,
    target_speed: Annotated[float | None, typer.Option(help="Evasive target speed as a fraction of the MAV's.")] = None,
    generations: Annotated[int | None, typer.Option(help="Generations to run (default 300).")] = None,
    seed: Annotated[int | None, typer.Option(help="Evolutionary seed (default 0).")] = None,
    epochs: Annotated[int | None, typer.Option(help="Epochs per individual per generation (default 4).")] = None,
    population: Annotated[int | None, typer.Option(help="GA population (default 30).")] = None,
    parents: Annotated[int | None, typer.Option(help="GA parents (default 5).")] = None,
    offspring: Annotated[int | None, typer.Option(help="Offspring per parent (default 5).")] = None,
    immigrants: Annotated[int | None, typer.Option(help="Random immigrants per generation (default 5).")] = None,
    mutation_probability: Annotated[float | None, typer.Option(help="Per-gene mutation chance (0.1).")] = None,
    mutation_range: Annotated[float | None, typer.Option(help="Mutation half-width (0.05).")] = None,
    init_range: Annotated[float | None, typer.Option(help="Initial gene half-width (10).")] = None,
    validation_epochs: Annotated[int | None, typer.Option(help="Validation set size (200).")] = None,
    validate_every: Annotated[int | None, typer.Option(help="Validate every N generations (25).")] = None,
    checkpoint_every: Annotated[int | None, typer.Option(help="Checkpoint every N generations (50).")] = None,
    checkpoint_seconds: Annotated[float | None, typer.Option(help="... or every S seconds (60).")] = None,
    config: Annotated[Path | None, typer.Option(help="TOML file with a whole experiment.")] = None,
    out: Annotated[Path | None, typer.Option(help="Run directory (default runs/<scenario>-arch<N>-seed<S>).")] = None,
    resume: Annotated[Path | None, typer.Option(help="Continue the run in this directory.")] = None,
    threads: Annotated[int | None, typer.Option(help="Kernel threads (default: all cores).")] = None,
    rrd: Annotated[Path | None, typer.Option(help="Also log fitness curves to this Rerun .rrd file.")] = None,
    quiet: Annotated[bool, typer.Option(help="No progress bar.")] = False,
) -> None:
    """Evolve controllers (SPEC 7) and save the champion as a self-describing JSON file."""
    set_threads(threads)
    overrides = dict(
        arch_factors={"pitch": pitch, "roll": roll, "hidden": hidden, "memory": memory, "input": input},
        scenario={"kind": scenario, "target_speed_fraction": target_speed},
        ga={"population": population, "parents": parents, "offspring_per_parent": offspring,
            "immigrants": immigrants, "mutation_probability": mutation_probability,
            "mutation_range": mutation_range, "init_range": init_range},
        generations=generations, seed=seed, epochs=epochs, validation_epochs=validation_epochs,
        validate_every=validate_every, checkpoint_every_generations=checkpoint_every,
        checkpoint_every_seconds=checkpoint_seconds,
    )
    if resume is not None:
        if config is not None or out is not None or arch is not None:
            raise MavError("--resume continues a run as configured: it takes no --config, --out or --arch")
        base = load_run_config(resume).model_dump(mode="json")
        exp = build_experiment(base, generations=generations)
        if exp.model_dump(exclude={"generations"}) != build_experiment(base, **overrides).model_dump(exclude={"generations"}):
            raise MavError("--resume changes nothing but --generations (the run's configuration is fixed)")
        run_dir = resume
    else:
        base = read_config_file(config) if config is not None else None
        exp = build_experiment(base, arch=arch, **overrides)
        run_dir = out if out is not None else default_run_dir(exp)
        prepare_run_dir(run_dir)
    flag = StopFlag()
    flag.install()
    rr_log = None
    if rrd is not None:
        from mav.evolver.rerun_log import FitnessLog

        rr_log = FitnessLog(rrd, exp)
    console.print(f"[bold]mav evolve[/]: {exp.scenario.kind} scenario, {exp.architecture.describe()}, "
                  f"seed {exp.seed}, {exp.generations} generations")
    t0 = time.perf_counter()
    with _progress_bar(exp.generations, quiet) as bar:
        task = bar.add_task("evolve", total=exp.generations, best="-", succ="-", champ="-", rate="-")
        rates = _Rates()

        def on_progress(p: GenProgress) -> None:
            rates.add(p)
            champ = "-" if p.champion_success_rate is None else f"{100 * p.champion_success_rate:.1f}%"
            bar.update(task, completed=p.generation + 1, best=f"{p.best_fitness:.1f}",
                       succ=f"{p.best_successes}/{exp.epochs}", champ=champ, rate=rates.text())
            if rr_log is not None:
                rr_log.log(p)

        result = evolve(exp, run_dir, resume=resume is not None, on_progress=on_progress, should_stop=flag)
    if rr_log is not None:
        rr_log.close()
    _report(result, exp, time.perf_counter() - t0, flag)


class _Rates:
    """Generations/s and agent-steps/s over the last few seconds."""

    def __init__(self) -> None:
        self.samples: list[tuple[float, int]] = []

    def add(self, p: GenProgress) -> None:
        self.samples.append((p.generation_s, p.agent_steps))
        self.samples = self.samples[-200:]

    def text(self) -> str:
        secs = sum(s for s, _ in self.samples) or 1e-9
        steps = sum(n for _, n in self.samples)
        return f"{len(self.samples) / secs:.1f} gen/s, {steps / secs / 1e6:.2f}M steps/s"


def _progress_bar(total: int, quiet: bool) -> Progress:
    return Progress(
        TextColumn("gen {task.completed}/{task.total}"),
        BarColumn(bar_width=24),
        TextColumn("best {task.fields[best]} ({task.fields[succ]} hits)"),
        TextColumn("champion {task.fields[champ]}"),
        TextColumn("{task.fields[rate]}"),
        TimeRemainingColumn(),
        console=console, disable=quiet, refresh_per_second=4,
    )


def _report(result, exp, secs: float, flag: StopFlag) -> None:
    champ = result.champion
    if result.status == "interrupted":
        console.print(f"[yellow]stopped by {flag.signal_name or 'request'}[/] after "
                      f"{result.generations_done} generations; checkpoint written.")
        console.print(f"continue with: mav evolve --resume {result.run_dir}")
    else:
        console.print(f"finished {result.generations_done} generations in {secs:.1f} s")
    if champ is not None:
        v = champ.validation
        console.print(f"champion: generation {champ.generation}, validation success "
                      f"{100 * v.success_rate:.1f}% (95% CI {100 * v.ci95[0]:.1f}-{100 * v.ci95[1]:.1f}%) "
                      f"on {v.epochs} epochs")
    path = result.run_dir / CHAMPION
    out_console.print(f"champion: {path}")
    out_console.print(f"  inspect: mav evaluate {path} --epochs 1000")
    out_console.print(f"  watch:   mav view {path}")
    out_console.print(f"  record:  mav record {path} -o flight.rrd")
    if result.status == "interrupted":
        raise typer.Exit(130)


def evaluate_command(
    file: Annotated[Path, typer.Argument(help="An individual file (champion.json) or a run directory.")],
    epochs: Annotated[int | None, typer.Option(help="Fresh epochs to test on (default: the run's validation set).")] = None,
    seed: Annotated[int | None, typer.Option(help="Seed of the fresh epochs (default 0).")] = None,
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
    threads: Annotated[int | None, typer.Option(help="Kernel threads (default: all cores).")] = None,
) -> None:
    """Success rate with its 95% Wilson interval, mean fitness and how the epochs ended."""
    from mav.shared.evaluate import evaluate_individual
    from mav.shared.individual import load_individual

    set_threads(threads)
    if epochs is not None and epochs < 1:
        raise MavError("--epochs must be at least 1")
    path = file / CHAMPION if file.is_dir() else file
    ind = load_individual(path)
    ev = evaluate_individual(ind, epochs=epochs, seed=seed)
    d = ev.to_dict()
    d["file"] = str(path)
    d["epoch_set"] = "validation" if epochs is None and seed is None else "fresh"
    if json_out:
        sys.stdout.write(json.dumps(d) + "\n")
        return
    lo, hi = d["ci95"]
    where = "the run's validation set" if d["epoch_set"] == "validation" else f"seed {ev.seed}"
    out_console.print(f"{path}: {ind.experiment.scenario.kind} scenario, {ind.experiment.architecture.describe()}")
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


def bench_command(
    json_out: Annotated[bool, typer.Option("--json", help="Print one JSON object on stdout.")] = False,
    generations: Annotated[int, typer.Option(help="Generations per measurement.")] = 200,
    scenarios: Annotated[str, typer.Option(help="Comma-separated scenarios to measure.")] = "static,evasive,team",
) -> None:
    """Kernel agent-steps per second (random and evolved controllers, 1 thread and all cores)."""
    from mav.evolver.bench import run_bench

    if generations < 1:
        raise MavError("--generations must be at least 1")
    kinds = [s.strip() for s in scenarios.split(",") if s.strip()]
    for k in kinds:
        if k not in ("static", "evasive", "team"):
            raise MavError(f"unknown scenario {k!r}: choose static, evasive or team")
    report = run_bench(generations=generations, scenarios=kinds, log=None if json_out else console.print)
    if json_out:
        sys.stdout.write(json.dumps(report) + "\n")


def register(app: typer.Typer) -> None:
    """Add the evolver's commands to the root app."""
    app.command("evolve")(evolve_command)
    app.command("evaluate")(evaluate_command)
    app.command("bench")(bench_command)


"""The evolution loop and its run directory (SPEC 7-9).

Per generation: the generation's epochs are drawn once (common random numbers), one kernel call
tests the whole population, the GA makes the next generation; every ``validate_every`` generations
(and at the last) the generation-best is measured on the validation set and may become the champion.

Run directory (SPEC 9), every file written atomically except the history, which is appended one row
per generation and cut back to the checkpoint on resume:
    config.json      the resolved experiment
    history.csv      one row per generation
    champion.json    the best validated individual so far
    bests/gen_NNNNNN.json   the generation-best of every validated generation (for the viewer)
    checkpoint.json  everything needed to resume bit-identically
"""

from __future__ import annotations

import csv
import io
import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mav.evolver import ga as GA
from mav.shared.config import Experiment
from mav.shared.errors import MavError
from mav.shared.evaluate import GenerationStarts, summarise, validation_starts
from mav.shared.individual import (
    Individual,
    atomic_write_text,
    load_individual,
    make_individual,
    save_individual,
)
from mav.shared.simulate import simulate

CONFIG, HISTORY, CHAMPION, CHECKPOINT, BESTS = "config.json", "history.csv", "champion.json", "checkpoint.json", "bests"
HISTORY_COLUMNS = [
    "generation", "best_fitness", "mean_fitness", "worst_fitness", "best_successes", "mean_successes",
    "best_half_successes", "mean_half_successes", "validation_success_rate", "champion_success_rate",
    "agent_steps", "wall_time_s",
]
CHECKPOINT_FORMAT = "mav-checkpoint"


@dataclass
class Progress:
    """What the loop reports after each generation (for progress bars and logs)."""

    generation: int
    generations: int
    best_fitness: float
    best_successes: int
    champion_success_rate: float | None
    agent_steps: int
    kernel_s: float
    generation_s: float
    validated: bool


@dataclass
class RunResult:
    """How a call of ``evolve`` ended."""

    run_dir: Path
    status: str  # "finished" or "interrupted"
    generations_done: int
    champion: Individual | None
    wall_s: float
    kernel_s: float
    agent_steps: int
    history: list[dict] = field(default_factory=list, repr=False)

    @property
    def champion_path(self) -> Path:
        return self.run_dir / CHAMPION


def prepare_run_dir(out: Path) -> None:
    """Create a new run directory; refuse one that holds a run or cannot be written."""
    if (out / CONFIG).exists():
        raise MavError(f"{out} already holds a run: use --resume {out} or choose another --out")
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / BESTS).mkdir(exist_ok=True)
        probe = out / ".write-test"
        probe.write_text("")
        probe.unlink()
    except OSError as e:
        raise MavError(f"cannot write the run directory {out}: {e.strerror or e}") from None


def default_run_dir(exp: Experiment, root: Path = Path("runs")) -> Path:
    """runs/<scenario>-arch<N>-seed<S>, with -2, -3, ... if taken."""
    num = exp.architecture.number
    base = f"{exp.scenario.kind}-arch{num if num is not None else 'custom'}-seed{exp.seed}"
    path = root / base
    i = 2
    while path.exists():
        path = root / f"{base}-{i}"
        i += 1
    return path


def load_run_config(run_dir: Path) -> Experiment:
    """The resolved experiment of a run directory."""
    path = Path(run_dir) / CONFIG
    try:
        return Experiment.model_validate_json(path.read_text())
    except FileNotFoundError:
        raise MavError(f"{run_dir} is not a run directory (no {CONFIG})") from None
    except ValueError as e:
        raise MavError(f"{path}: invalid configuration ({str(e).splitlines()[0]})") from None


def _write_checkpoint(run_dir: Path, state: GA.GAState, champion: Individual | None, history_rows: int,
                      wall_s: float, kernel_s: float, agent_steps: int) -> None:
    doc = {
        "format": CHECKPOINT_FORMAT,
        "version": 1,
        "generation": state.generation,
        "population": state.population.tolist(),
        "history_rows": history_rows,
        "champion_generation": None if champion is None else champion.generation,
        "wall_s": wall_s,
        "kernel_s": kernel_s,
        "agent_steps": agent_steps,
        "rng": "every stream is derived from (seed, purpose, generation): nothing else to store",
    }
    atomic_write_text(run_dir / CHECKPOINT, json.dumps(doc))


def _read_checkpoint(run_dir: Path, exp: Experiment) -> dict:
    path = run_dir / CHECKPOINT
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError:
        raise MavError(f"{run_dir} has no {CHECKPOINT} to resume from") from None
    except json.JSONDecodeError as e:
        raise MavError(f"{path}: not valid JSON ({e.msg})") from None
    if not isinstance(doc, dict) or doc.get("format") != CHECKPOINT_FORMAT:
        raise MavError(f"{path}: not a mav checkpoint")
    pop = np.asarray(doc["population"], dtype=np.float64)
    if pop.shape != (exp.ga.population, exp.genome_length):
        raise MavError(f"{path}: population shape {pop.shape} does not match the configuration")
    doc["population"] = pop
    return doc


def _read_history(run_dir: Path, rows: int) -> list[dict]:
    path = run_dir / HISTORY
    if not path.exists():
        return []
    with path.open(newline="") as f:
        out = [r for r in csv.DictReader(f)]
    if len(out) < rows:
        raise MavError(f"{path} has {len(out)} rows, the checkpoint expects {rows}")
    return out[:rows]


def _fmt(v: float | None) -> str:
    return "" if v is None else repr(float(v))


def evolve(exp: Experiment, out: Path | str | None = None, *, resume: bool = False,
           on_progress: Callable[[Progress], None] | None = None,
           should_stop: Callable[[], bool] | None = None) -> RunResult:
    """Run (or with ``resume``, continue) the evolution of ``exp`` in the run directory ``out``."""
    run_dir = Path(out) if out is not None else default_run_dir(exp)
    champion: Individual | None = None
    if resume:
        ck = _read_checkpoint(run_dir, exp)
        state = GA.GAState(ck["population"], int(ck["generation"]))
        history = _read_history(run_dir, int(ck["history_rows"]))
        if ck.get("champion_generation") is not None:
            champion = load_individual(run_dir / CHAMPION)
        wall0, kernel_s, agent_steps = float(ck["wall_s"]), float(ck["kernel_s"]), int(ck["agent_steps"])
        atomic_write_text(run_dir / CONFIG, exp.model_dump_json(indent=1) + "\n")
    else:
        prepare_run_dir(run_dir)
        atomic_write_text(run_dir / CONFIG, exp.model_dump_json(indent=1) + "\n")
        state = GA.initial(exp.ga, exp.genome_length, exp.seed)
        history = []
        wall0, kernel_s, agent_steps = 0.0, 0.0, 0
    # rewrite the history up to the checkpoint (drops rows a killed run wrote after it)
    buf = io.StringIO()
    w = csv.DictWriter(buf, HISTORY_COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(history)
    atomic_write_text(run_dir / HISTORY, buf.getvalue())
    sc, arch = exp.scenario, exp.architecture
    val_starts = validation_starts(exp)
    epochs_of = GenerationStarts(exp)  # blocks of generations' epochs and GA draws, kept across
    draws = GA.reproduction_draws(exp.ga, exp.genome_length, exp.seed)  # generations
    t_start = time.perf_counter()
    last_ckpt = t_start
    status = "finished"
    hist_file = (run_dir / HISTORY).open("a", newline="")
    writer = csv.writer(hist_file, lineterminator="\n")
    try:
        while state.generation < exp.generations:
            g = state.generation
            t_gen = time.perf_counter()
            starts = epochs_of.get(g)
            t_k = time.perf_counter()
            result, _ = simulate(state.population, sc, arch, starts)
            k_s = time.perf_counter() - t_k
            fit, succ, half = result.fitness, result.successes, result.half_successes
            best = result.best
            steps = result.agent_steps
            val_rate = None
            validated = g % exp.validate_every == 0 or g == exp.generations - 1
            if validated:
                t_k = time.perf_counter()
                vres, _ = simulate(state.population[best], sc, arch, val_starts)
                k_s += time.perf_counter() - t_k
                steps += vres.agent_steps
                val = summarise(vres, exp)
                val_rate = val.success_rate
                ind = make_individual(exp, state.population[best], generation=g, fitness=float(fit[best]),
                                      successes=int(succ[best]), validation=val.measurement())
                save_individual(ind, run_dir / BESTS / f"gen_{g:06d}.json")
                if champion is None or _better(ind, champion):
                    champion = ind
                    save_individual(ind, run_dir / CHAMPION)
            kernel_s += k_s
            agent_steps += steps
            wall = wall0 + time.perf_counter() - t_start
            mean_fit, worst_fit = fit.mean(), fit.min()
            if not np.isfinite(mean_fit):  # only NaN-safe reductions when needed (they cost 10x)
                mean_fit, worst_fit = np.nanmean(fit), np.nanmin(fit)
            row = [g, _fmt(fit[best]), _fmt(mean_fit), _fmt(worst_fit), int(succ[best]),
                   _fmt(succ.mean()), int(half[best]), _fmt(half.mean()), _fmt(val_rate),
                   _fmt(champion.validation.success_rate if champion else None), steps, f"{wall:.3f}"]
            writer.writerow(row)
            hist_file.flush()
            history.append(dict(zip(HISTORY_COLUMNS, (str(v) for v in row), strict=True)))
            state = GA.tell(state, fit, exp.ga, exp.seed, draws)
            stop = should_stop() if should_stop else False
            now = time.perf_counter()
            if (stop or state.generation % exp.checkpoint_every_generations == 0
                    or now - last_ckpt >= exp.checkpoint_every_seconds or state.generation == exp.generations):
                _write_checkpoint(run_dir, state, champion, len(history), wall, kernel_s, agent_steps)
                last_ckpt = now
            if on_progress:
                on_progress(Progress(g, exp.generations, float(fit[best]), int(succ[best]),
                                     champion.validation.success_rate if champion else None,
                                     steps, k_s, now - t_gen, validated))
            if stop and state.generation < exp.generations:
                status = "interrupted"
                break
    finally:
        hist_file.close()
    wall = wall0 + time.perf_counter() - t_start
    return RunResult(run_dir, status, state.generation, champion, wall, kernel_s, agent_steps, history)


def _better(a: Individual, b: Individual) -> bool:
    """Champion order (SPEC 8): higher validation success rate, ties: higher validation fitness."""
    va, vb = a.validation, b.validation
    return (va.success_rate, va.fitness) > (vb.success_rate, vb.fitness)

"""`mav bench`: kernel throughput in agent-steps per second, and the cost outside the kernel.

One agent-step is one MAV advancing one step. Each case runs generation-shaped batches (the GA's
population x the experiment's epochs, new epochs every generation, as evolution does) through
``simulate`` and divides the agent-steps by the time spent in the kernel call; the generations are
split into rounds, thread counts alternate round by round, and the best round counts (the usual
guard against a machine whose load changes while it measures).
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from importlib import resources

import numba
import numpy as np

from mav.evolver.run import evolve
from mav.shared import seeding
from mav.shared.config import GA, SCENARIO_KINDS, SCENARIOS, Experiment
from mav.shared.errors import MavError
from mav.shared.individual import Individual, parse_individual
from mav.shared.scenarios.base import TRANSFER_PERTURBATIONS
from mav.shared.simulate import sample_starts, simulate

# Evolved controllers shipped for benchmarking (evolved by mav itself; see saved_individuals/README.md).
EVOLVED = {kind: spec.champion_file for kind, spec in SCENARIOS.items() if spec.champion_file}
CITY_CASE = "city"
"""The static target in the default city with its five rays (docs/model.md §11): a case beside the kinds."""
PERTURBED_CASE = "perturbed"
"""The static target with every perturbation on (``TRANSFER_PERTURBATIONS``, docs/model.md §14)."""
CASE_FILES = {**EVOLVED, CITY_CASE: "evolved_city_arch5.json", PERTURBED_CASE: EVOLVED["static"]}
"""What ``mav bench --scenarios`` can measure, each with its packaged controller: the kinds, the city
and the perturbed static target."""
BENCH_CASES: tuple[str, ...] = tuple(CASE_FILES)


def packaged_individual(kind: str) -> Individual:
    """The evolved controller shipped for the ``kind`` scenario (or the city case)."""
    name = CASE_FILES.get(kind)
    if name is None:
        raise MavError(f"no evolved controller is packaged for the {kind} scenario (its ScenarioSpec.champion_file)")
    text = resources.files("mav.shared").joinpath("data", name).read_text()
    ind = parse_individual(text, f"mav/shared/data/{name}")
    if kind == PERTURBED_CASE:
        exp = ind.experiment
        sc = type(exp.scenario).model_validate({**exp.scenario.model_dump(), **TRANSFER_PERTURBATIONS})
        ind = ind.model_copy(update={"experiment": exp.model_copy(update={"scenario": sc})})
    return ind


def _throughput(exp: Experiment, genomes_for: Callable[[int], np.ndarray], generations: int,
                thread_counts: list[int], rounds: int = 5) -> dict[int, dict]:
    """Agent-steps/s per thread count: the best of ``rounds`` rounds, the thread counts interleaved
    round by round so that a change in the machine's load touches them alike."""
    sc, arch = exp.scenario, exp.architecture
    simulate(genomes_for(0), sc, arch, sample_starts(sc, arch, exp.epochs, seeding.stream(99, 0)))  # compile
    per_round = max(1, generations // rounds)
    best: dict[int, dict] = {}
    for r in range(rounds):
        for th in thread_counts:
            numba.set_num_threads(th)
            steps, kernel_s = 0, 0.0
            for g in range(r * per_round, (r + 1) * per_round):
                starts = sample_starts(sc, arch, exp.epochs, seeding.stream(12345, seeding.EPOCHS, g))
                pop = genomes_for(g)
                t = time.perf_counter()
                res, _ = simulate(pop, sc, arch, starts)
                kernel_s += time.perf_counter() - t
                steps += res.agent_steps
            rate = steps / kernel_s
            if th not in best or rate > best[th]["agent_steps_per_s"]:
                best[th] = {"agent_steps_per_s": rate, "kernel_ms_per_generation": 1e3 * kernel_s / per_round}
    return best


def run_bench(*, generations: int = 200, scenarios: list[str] | None = None,
              log: Callable[[str], None] | None = None) -> dict:
    """Measure every case at 1 thread and at all cores; returns a JSON-ready report."""
    say = log or (lambda _s: None)
    scenarios = scenarios or list(CASE_FILES)  # every kind that ships an evolved controller, and the city
    all_threads = numba.config.NUMBA_NUM_THREADS
    thread_counts = sorted({1, all_threads})
    report: dict = {"threads": thread_counts, "generations": generations, "cases": {}}
    n_cases = 2 * len(scenarios)
    say(f"mav bench: {n_cases} cases (random and evolved controllers) x {len(thread_counts)} thread counts, "
        f"{generations} generations each, then one {generations}-generation evolution: about "
        f"{_duration(estimated_seconds(generations, len(scenarios)))} on a 2-core machine")
    before = numba.get_num_threads()
    try:
        for kind in scenarios:
            ind = packaged_individual(kind)
            exp = ind.experiment
            P = exp.population
            evolved = np.tile(ind.genome_array, (P, 1))
            G = exp.genome_length

            def random_pop(g: int, _G=G, _exp=exp) -> np.ndarray:
                rng = seeding.stream(777, seeding.INIT, g)
                return rng.uniform(-GA().init_range, GA().init_range, size=(_exp.population, _G))

            for label, genomes_for in (("random", random_pop), ("evolved", lambda g, e=evolved: e)):
                case = f"{kind}/{label}"
                entry = {"scenario": exp.scenario.kind, "city": exp.scenario.world.city is not None,
                         "controller": label, "architecture": exp.architecture.number,
                         "population": P, "epochs": exp.epochs, "agent_steps_per_s": {}}
                say(f"{case:16s} measuring ...")
                measured = _throughput(exp, genomes_for, generations, thread_counts)
                for th in thread_counts:
                    m = measured[th]
                    entry["agent_steps_per_s"][str(th)] = m["agent_steps_per_s"]
                    entry.setdefault("kernel_ms_per_generation", {})[str(th)] = m["kernel_ms_per_generation"]
                    say(f"{case:16s} {th} thr {m['agent_steps_per_s'] / 1e6:6.2f} M agent-steps/s "
                        f"({m['kernel_ms_per_generation']:.1f} ms/generation)")
                if len(thread_counts) > 1:
                    sps = entry["agent_steps_per_s"]
                    entry["speedup"] = sps[str(all_threads)] / sps["1"]
                    say(f"{case:16s} {all_threads} threads / 1 thread: {entry['speedup']:.2f}x")
                report["cases"][case] = entry
        report["cost_per_agent_step_vs_static"] = _relative_costs(report, say)
        report["vector_env"] = vector_env_throughput(log=say)
        report["six_dof"] = six_dof_throughput(epochs=max(4, generations // 20), log=say)
        numba.set_num_threads(all_threads)
        report["outside_kernel"] = _outside_kernel(generations, report, say)
    finally:
        numba.set_num_threads(before)
    return report


def vector_env_throughput(*, num_envs: int = 1024, steps: int = 300, rounds: int = 3,
                          log: Callable[[str], None] | None = None) -> dict:
    """Agent-steps/s of ``mav.envs.MavVectorEnv`` (static, arch 5): N MAVs per ``step`` call, one thread.

    Counted through the whole Gymnasium API (action checks, one stepper call, outputs); two action
    streams: end unit held off (long episodes, as an evolved controller flies) and uniform random
    actions (half fire at once: many autoresets). The best of ``rounds`` rounds counts.
    """
    from mav.envs import MavVectorEnv  # the envs are not part of evolution: imported when measured

    say = log or (lambda _s: None)
    env = MavVectorEnv("static", num_envs, arch=5)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    random_actions = rng.uniform(-1.0, 1.0, (16, num_envs, env.single_action_space.shape[0]))
    flying = random_actions.copy()
    flying[..., -1] = -1.0
    out: dict = {"num_envs": num_envs, "threads": 1, "agent_steps_per_s": {}}
    for label, acts in (("end_unit_off", flying), ("random", random_actions)):
        for k in range(16):
            env.step(acts[k])  # compile and warm up
        best = 0.0
        for _ in range(rounds):
            t = time.perf_counter()
            for k in range(steps):
                env.step(acts[k % 16])
            best = max(best, num_envs * steps / (time.perf_counter() - t))
        out["agent_steps_per_s"][label] = best
        say(f"vector env N={num_envs} {label:12s} 1 thr {best / 1e6:6.2f} M agent-steps/s")
    return out


def six_dof_throughput(*, epochs: int = 10, log: Callable[[str], None] | None = None) -> dict:
    """6-DoF epochs per CPU-second on one core (``mav transfer``'s flight: JSBSim, mav_wing, the
    autopilot, docs/model.md §13): the shipped static champion on ``epochs`` fresh epochs (seed 1),
    in this process; with the simulated seconds flown per CPU-second."""
    from mav.shared.evaluate import evaluation_starts
    from mav.transfer import fly_epoch  # not part of evolution: imported when measured

    say = log or (lambda _s: None)
    ind = packaged_individual("static")
    exp = ind.experiment
    st = evaluation_starts(exp, epochs=epochs, seed=1)
    t, flown = time.process_time(), 0.0
    for e in range(epochs):
        r = fly_epoch(ind.genome_array, exp.scenario, exp.architecture, st.mav_pos[e, 0],
                      float(st.mav_azimuth_rad[e, 0]), st.target_pos[e])
        flown += r.time_s
    cpu = time.process_time() - t
    out = {"individual": "static", "architecture": exp.architecture.number, "epochs": epochs,
           "epochs_per_cpu_s": epochs / cpu, "simulated_s_per_cpu_s": flown / cpu}
    say(f"6-DoF (JSBSim)   1 core {out['epochs_per_cpu_s']:6.2f} epochs/s ({out['simulated_s_per_cpu_s']:.0f} "
        "simulated s per CPU-second)")
    return out


def estimated_seconds(generations: int, n_scenarios: int) -> float:
    """Wall time of ``run_bench`` on a 2-core machine: about 5 minutes for the default (measured)."""
    return 60.0 * n_scenarios * generations / 200 + 10.0


def _duration(secs: float) -> str:
    return f"{secs:.0f} s" if secs < 120 else f"{secs / 60:.0f} min"


def _relative_costs(report: dict, say: Callable[[str], None]) -> dict:
    """Time per agent-step of the evasive, team, city and perturbed cases relative to the static case
    (1 thread)."""
    out = {}
    cases = report["cases"]
    for label in ("random", "evolved"):
        base = cases.get(f"static/{label}")
        if base is None:
            continue
        for kind in (*SCENARIO_KINDS[1:], CITY_CASE, PERTURBED_CASE):
            other = cases.get(f"{kind}/{label}")
            if other is not None:
                ratio = base["agent_steps_per_s"]["1"] / other["agent_steps_per_s"]["1"]
                out[f"{kind}/{label}"] = ratio
                say(f"{kind}/{label}: {ratio:.2f}x static's time per agent-step")
    return out


def _outside_kernel(generations: int, report: dict, say: Callable[[str], None]) -> dict:
    """Wall time per generation that a real evolution (paper settings) spends outside the kernel."""
    exp = Experiment(generations=generations, validate_every=25)
    with tempfile.TemporaryDirectory() as tmp:
        evolve(exp.model_copy(update={"generations": 2}), f"{tmp}/warm")  # compile everything once
        t = time.perf_counter()
        res = evolve(exp, f"{tmp}/run")
        wall = time.perf_counter() - t
    outside_ms = 1e3 * (wall - res.kernel_s) / generations
    kernel_ms = 1e3 * res.kernel_s / generations
    out = {"generations": generations, "outside_ms_per_generation": outside_ms,
           "kernel_ms_per_generation": kernel_ms, "outside_share": outside_ms / (outside_ms + kernel_ms)}
    evolved = report["cases"].get("static/evolved")
    if evolved:
        k = evolved["kernel_ms_per_generation"][str(max(report["threads"]))]
        out["outside_share_vs_evolved_generation"] = outside_ms / (outside_ms + k)
    say(f"outside the kernel: {outside_ms:.2f} ms/generation, {100 * out['outside_share']:.1f}% of "
        f"a {generations}-generation arch-5 run")
    if evolved:
        say(f"  {100 * out['outside_share_vs_evolved_generation']:.1f}% next to an evolved population's kernel time")
    return out

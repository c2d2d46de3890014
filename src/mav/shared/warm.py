"""The kernel's compile, said while it happens, and done ahead (``mav warm``).

numba compiles each of the kernel's entry points (``kernel.batch``) the first time a run uses it
and caches the machine code (``NUMBA_CACHE_DIR``, else ``__pycache__`` beside the sources); a
later run loads it in well under a second. ``CompileNotice`` prints one line once a compile has run for two
seconds (which entry point, and why: the first run on this machine, or the kernel changed since
its last compile here) and one when it ends, with its duration. ``warm`` runs every path once on a tiny
batch, so that batch jobs, clusters and CI pay the compile up front (docs/model.md §12).
"""

from __future__ import annotations

import os
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba.core import event

__all__ = ["PATHS", "CompileNotice", "compile_notice", "warm"]


def _reason(dispatcher) -> str:
    """Why numba compiles ``dispatcher``: no cache index of it yet, or one from another kernel."""
    try:
        index = dispatcher._cache._cache_file._index_path
    except AttributeError:  # not a cached function
        return "not cached"
    if os.path.exists(index):
        return "the kernel changed since its last compile here, or this path is new"
    return "first run on this machine"


class CompileNotice(event.Listener):
    """Says when numba compiles one of mav's functions for longer than ``after`` seconds, and how
    long it took (outermost compiles only: a compile of a callee is part of its caller's). Short
    compiles (a helper loaded from the cache, an entry point of a few seconds) stay silent."""

    def __init__(self, log: Callable[[str], None], after: float = 2.0):
        self.log = log
        self.after = after
        self.enabled = True  # the log function may read it (``mav evolve --quiet``)
        self.depth = 0
        self.t0 = 0.0
        self.timer: threading.Timer | None = None
        self.said = False
        self.compiled_s = 0.0
        """Seconds spent in outermost compiles since it was made, mav's and others' (the progress
        rates of ``mav evolve`` leave them out)."""
        self._t_outer = 0.0

    def _say(self, name: str, reason: str) -> None:
        self.said = True
        later = "" if reason == "not cached" else "; cached for later runs, `mav warm` compiles every path ahead"
        self.log(f"compiling the kernel: {name} ({reason}{later}) ...")

    def on_start(self, ev):
        self.depth += 1
        if self.depth > 1:
            return
        self._t_outer = time.perf_counter()
        disp = ev.data["dispatcher"]
        if not disp.py_func.__module__.startswith("mav."):
            return
        self.t0 = time.perf_counter()
        self.said = False
        self.timer = threading.Timer(self.after, self._say, (disp.py_func.__name__, _reason(disp)))
        self.timer.daemon = True
        self.timer.start()

    def on_end(self, ev):
        self.depth -= 1
        if self.depth > 0:
            return
        self.compiled_s += time.perf_counter() - self._t_outer
        if self.timer is None:
            return
        self.timer.cancel()
        self.timer.join()
        self.timer = None
        if self.said:
            self.log(f"compiled {ev.data['dispatcher'].py_func.__name__} in {time.perf_counter() - self.t0:.1f} s")


def compile_notice(log: Callable[[str], None]):
    """A context manager: ``CompileNotice(log)`` listens while it is open."""
    return event.install_listener("numba:compile", CompileNotice(log))


@dataclass(frozen=True)
class _Path:
    name: str
    what: str
    kind: str = "static"
    lanes: bool = True
    record: bool = False
    city: bool = False
    perturbed: bool = False


PATHS = (
    _Path("single-lanes", "one MAV (static and evasive targets) on the SIMD lanes: evolution, mav evaluate"),
    _Path("team-lanes", "the team on the SIMD lanes", kind="team"),
    _Path("single-city", "one MAV in a city (docs/model.md §11), on the lanes", city=True),
    _Path("team-city", "a team in a city, on the lanes", kind="team", city=True),
    _Path("single-record", "replays of one MAV: mav view, mav record (the scalar driver)", record=True),
    _Path("team-record", "replays of a team", kind="team", record=True),
    _Path("single-city-record", "replays of one MAV in a city", record=True, city=True),
    _Path("team-city-record", "replays of a team in a city", kind="team", record=True, city=True),
    _Path("single", "one MAV on the scalar driver without recording (simulate(lanes=False): tests)", lanes=False),
    _Path("team", "the team on the scalar driver without recording (tests)", kind="team", lanes=False),
    _Path("env", "the per-step entry point of the Gymnasium and PettingZoo envs (mav.envs)"),
    _Path("single-perturbed", "one MAV with the perturbations (docs/model.md §14), on the lanes", perturbed=True),
)
"""Every path a run may compile: each an entry point of ``kernel.batch`` (or the envs' stepper)
with one combination of argument types, under the default readings; a run under another reading
(docs/model.md §10.8) compiles its own lanes entry point the first time (``batch.lanes_entry``), and
so does a replay of a perturbed run (its scalar driver)."""


def run_path(path: _Path) -> None:
    """Run ``path`` once on a tiny batch (what compiles it, or loads it from the cache)."""
    from mav.shared.config import Architecture, Scenario
    from mav.shared.network import genome_length
    from mav.shared.scenarios.base import World
    from mav.shared.scenarios.city import City
    from mav.shared.seeding import stream
    from mav.shared.simulate import sample_starts, simulate

    if path.name == "env":
        from mav.envs import MavVectorEnv

        env = MavVectorEnv("static", 2)
        env.reset(seed=0)
        env.step(np.zeros(env.action_space.shape))
        return
    from mav.shared.scenarios.base import TRANSFER_PERTURBATIONS

    sc = Scenario(kind=path.kind, energy_steps=20, **({"world": World(city=City())} if path.city else {}),
                  **(TRANSFER_PERTURBATIONS if path.perturbed else {}))
    arch = Architecture.from_number(1 if path.kind == "team" else 5)
    g = stream(0, 0).uniform(-1.0, 1.0, (2, genome_length(arch, sc.n_inputs)))
    simulate(g, sc, arch, sample_starts(sc, arch, 2, stream(0, 1)), record=path.record, lanes=path.lanes)


def process_groups(chosen: list[_Path], jobs: int) -> list[list[_Path]]:
    """``chosen`` in at most ``jobs`` groups, one process each: one MAV's paths in one, the team's
    in the other. The paths of a kind share their entry points' callees, which a process compiles
    once; the envs' stepper and the perturbed lanes (docs/model.md §14) go with the team, which leaves
    the two near equal (cold, on a 2-core machine)."""
    if jobs <= 1:
        return [chosen] if chosen else []
    with_team = {"env", "single-perturbed"}
    groups = [[p for p in chosen if p.kind != "team" and p.name not in with_team],
              [p for p in chosen if p.kind == "team" or p.name in with_team]]
    return [g for g in groups if g]


def warm(names: list[str] | None = None, log: Callable[[str], None] = print, jobs: int = 1) -> dict[str, float]:
    """Compile (or load from the cache) every path in ``names`` (default: all); seconds per path.
    ``jobs`` above 1: the groups of ``process_groups`` compile side by side, each in a process of
    its own (``python -m mav.shared.warm``) that writes to the same numba cache."""
    chosen = [p for p in PATHS if names is None or p.name in names]
    groups = process_groups(chosen, jobs)
    if len(groups) > 1:
        return _warm_in_processes(groups, log)
    took = {}
    for path in chosen:
        t = time.perf_counter()
        run_path(path)
        took[path.name] = time.perf_counter() - t
        log(f"{path.name:19s} {took[path.name]:6.1f} s  {path.what}")
    return took


def _warm_in_processes(groups: list[list[_Path]], log: Callable[[str], None]) -> dict[str, float]:
    """One process per group; each says ``name seconds`` per path it has ready, logged here as it comes."""
    from mav.shared.errors import MavError

    said: queue.Queue = queue.Queue()
    procs = [subprocess.Popen([sys.executable, "-m", "mav.shared.warm", ",".join(p.name for p in g)],
                              stdout=subprocess.PIPE, text=True) for g in groups]

    def relay(proc):
        for line in proc.stdout:
            said.put(line)
        said.put(None)

    for proc in procs:
        threading.Thread(target=relay, args=(proc,), daemon=True).start()
    by_name = {p.name: p for p in PATHS}
    took: dict[str, float] = {}
    open_streams = len(procs)
    while open_streams:
        line = said.get()
        if line is None:
            open_streams -= 1
            continue
        name, seconds = line.split()
        took[name] = float(seconds)
        log(f"{name:19s} {took[name]:6.1f} s  {by_name[name].what}")
    failed = [(g, proc.wait()) for g, proc in zip(groups, procs, strict=True)]
    for group, code in failed:
        if code != 0:
            raise MavError(f"mav warm: the process compiling {', '.join(p.name for p in group)} "
                           f"failed (exit {code}; its error is above)")
    return took


def _child(names: str) -> None:
    """A process of ``_warm_in_processes``: the paths ``names`` (comma-separated), one line each
    on stdout; a compile's notice on stderr, as in one process."""
    by_name = {p.name: p for p in PATHS}
    with compile_notice(lambda line: print(line, file=sys.stderr, flush=True)):
        for name in names.split(","):
            t = time.perf_counter()
            run_path(by_name[name])
            print(f"{name} {time.perf_counter() - t:.3f}", flush=True)


if __name__ == "__main__":
    _child(sys.argv[1])

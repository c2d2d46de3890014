"""The batch kernel: every (individual x epoch) episode of a generation in one compiled call.

``batch.run_batch`` runs all episodes to their ends (docs/model.md §2-§6): it senses, runs the
network, rotates, moves, spends energy and checks the end conditions of each MAV of each episode,
for the static, evasive and team scenarios alike, through one of its entry points (one MAV or the
team, on the SIMD lanes or the scalar drivers, recorded or not, in a city or not), each compiled
the first time a run uses it. Replays call it with recording switched on, so what the viewer
shows is what evolution measured.

Parts: ``params`` (the model's scalars by name), ``rules`` (the rules of an episode: endings,
energy, hits, the damage window, the episode's end, detection; one function each), ``step`` (one
MAV's step), ``episode`` (the single-MAV and the team scalar drivers), ``lanes`` (the same
episodes on SIMD lanes), ``batch`` (entry points, scratch, scoring), ``pool`` (the batch's
threads, which wait for a job in compiled code), ``record``
(recording layout and named views), ``stepper`` (the envs' per-step entry point), ``fmath``
(sin/cos, tanh and atan2 as branch-free polynomials, docs/model.md §12), ``intrinsics`` (the
atomic add and load and the spin-wait hint, with pure-Python twins for ``NUMBA_DISABLE_JIT=1``), ``city`` (range sensors and
crashes, docs/model.md §11), ``cache`` (numba's cache, invalidated by an edit of any of these
files). Helpers are ``forceinline``: LLVM inlines them, numba compiles each once.
"""

from mav.shared.kernel import cache  # noqa: F401 -- first: registers the cache locator before any njit

# isort: split
from mav.shared.kernel.batch import best_index, run_batch, score
from mav.shared.kernel.episode import run_single_episode, run_team_episode
from mav.shared.kernel.params import (
    KIND_CODES,
    KIND_EVASIVE,
    KIND_STATIC,
    KIND_TEAM,
    Params,
    kernel_params,
)
from mav.shared.kernel.record import (
    N_REC_MAV,
    N_REC_TARGET,
    R_DIST,
    R_ENERGY,
    R_FLYING,
    R_FWD,
    R_POS,
    R_UP,
    Recording,
)
from mav.shared.kernel.rules import (
    CRASHED,
    ENDING_NAMES,
    FAIL,
    FIRED_AWAY,
    FLYING,
    HALF_SUCCESS,
    HIT,
    LEFT_BOX,
    OUT_OF_ENERGY,
    SUCCESS,
)
from mav.shared.kernel.step import (
    MEM_ELMAN,
    MEM_JORDAN,
    MEM_NONE,
    epoch_uniform,
    flee,
    network,
    rotate,
    rotate_scalar,
    sense,
    sense_scalar,
)

__all__ = [
    "CRASHED", "ENDING_NAMES", "FAIL", "FIRED_AWAY", "FLYING", "HALF_SUCCESS", "HIT", "KIND_CODES", "KIND_EVASIVE",
    "KIND_STATIC", "KIND_TEAM", "LEFT_BOX", "MEM_ELMAN", "MEM_JORDAN", "MEM_NONE", "N_REC_MAV", "N_REC_TARGET",
    "OUT_OF_ENERGY", "R_DIST", "R_ENERGY", "R_FLYING", "R_FWD", "R_POS", "R_UP", "SUCCESS", "Params", "Recording",
    "best_index", "epoch_uniform", "flee", "kernel_params", "network", "rotate", "rotate_scalar", "run_batch",
    "run_single_episode", "run_team_episode", "score", "sense", "sense_scalar",
]

"""What every mav env shares: the scenario from options, the spaces, and N episodes in arrays.

``EpisodeBatch`` holds the state of N episodes of M MAVs and advances them through
``mav.shared.kernel.stepper`` (one compiled call per step for all N), so the single-MAV env
(N = 1), the vector env (N) and the team env (N = 1, M agents) all fly the kernel's own step.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import gymnasium
import numpy as np
from pydantic import ValidationError

from mav.shared import kernel as K
from mav.shared.config import SCENARIO_FIELDS as ALL_SCENARIO_FIELDS
from mav.shared.config import Architecture, Scenario
from mav.shared.errors import MavError, real_array, validation_line
from mav.shared.kernel import stepper as S
from mav.shared.kernel.params import angle_divisor, distance_divisor
from mav.shared.simulate import Starts, flee_directions, kernel_array, sample_starts

SCENARIO_FIELDS: tuple[str, ...] = tuple(f for f in ALL_SCENARIO_FIELDS if f != "kind")
START_OPTIONS = ("starts", "epoch", "mav_pos", "mav_azimuth_rad", "target_pos", "target_seed")
OUTCOME_NAMES = ("fail", "half_success", "success")
MAX_NUM_ENVS = 1_000_000
"""Most episodes of one vector env (and rows of a ``ChampionPolicy``): about 2 GB at the bound."""
BYTES_PER_ENV = 2048
"""An upper estimate of one episode's memory in a vector env (state, observations, pooled starts)."""


def check_batch(n: Any, what: str) -> int:
    """``n`` episodes (or policy rows) as an int from 1 to MAX_NUM_ENVS that fits in the machine's memory."""
    from mav.shared.config import available_memory_bytes

    if not isinstance(n, (int, np.integer)) or isinstance(n, (bool, np.bool_)) or not 1 <= n <= MAX_NUM_ENVS:
        raise EnvOptionError(f"{what} must be an integer from 1 to {MAX_NUM_ENVS:,}, not {n!r}")
    have = available_memory_bytes()
    if have is not None and int(n) * BYTES_PER_ENV > have:
        raise EnvOptionError(f"{what} {n:,} would need about {int(n) * BYTES_PER_ENV / 2**30:.1f} GiB; "
                             f"{have / 2**30:.1f} GiB is available")
    return int(n)


class EnvOptionError(MavError, ValueError):
    """A bad env option, action or start condition, stated in one line."""


def make_scenario(kind: str, scenario: Scenario | dict | None = None, **fields: Any) -> Scenario:
    """The ``kind`` scenario: ``scenario`` (a Scenario or a dict of its fields) updated by ``fields``."""
    base: dict[str, Any] = {}
    if isinstance(scenario, Scenario):
        base = scenario.model_dump()
        if scenario.kind != kind:
            raise EnvOptionError(f"scenario kind {scenario.kind!r} given to a {kind!r} env")
    elif isinstance(scenario, dict):
        base = dict(scenario)
    elif scenario is not None:
        raise EnvOptionError(f"scenario must be a mav Scenario or a dict, not {type(scenario).__name__}")
    for name in (*base, *fields):
        if name not in SCENARIO_FIELDS and name != "kind":
            raise EnvOptionError(f"unknown scenario field {name!r}; the fields are: {', '.join(SCENARIO_FIELDS)}")
    if base.get("kind", kind) != kind:
        raise EnvOptionError(f"scenario kind {base['kind']!r} given to a {kind!r} env")
    data = {**base, **fields, "kind": kind}
    try:
        sc = Scenario.model_validate(data)
    except ValidationError as e:
        raise EnvOptionError(f"bad scenario option: {validation_line(e)}") from None
    if sc.world.city is not None:
        raise EnvOptionError("the envs fly the empty box: a city (world.city, docs/model.md §11) is for "
                             "mav evolve and mav evaluate")
    return sc


def make_architecture(arch: int | Architecture | dict) -> Architecture:
    """Architecture ``arch``: a Table I number (1-24), an Architecture, or a dict of its factors."""
    try:
        if isinstance(arch, Architecture):
            return arch
        if isinstance(arch, dict):
            return Architecture.model_validate(arch)
        if isinstance(arch, (int, np.integer)) and not isinstance(arch, bool):
            return Architecture.from_number(int(arch))
    except (ValidationError, ValueError) as e:
        raise EnvOptionError(f"bad architecture: {validation_line(e) if isinstance(e, ValidationError) else e}") from None
    raise EnvOptionError(f"arch must be a number 1-24, an Architecture or a dict, not {arch!r}")


def observation_names(scenario: Scenario, arch: Architecture) -> tuple[str, ...]:
    """Names of the sensor inputs (docs/model.md §3), in observation order."""
    if arch.input == "discrete":
        phi = "phi_level" if scenario.discrete_roll == "levels5" else "phi_sign"
        names = ("psi_sign", "theta_sign", phi, "target_in_radius")
    else:  # the continuous scales (docs/model.md §10.8)
        a = _ANGLE_SUFFIX[scenario.angle_scale]
        names = (f"psi_{a}", f"theta_{a}", f"phi_{a}", _DISTANCE_NAME[scenario.distance_scale])
    return names + scenario.spec.extra_inputs


_ANGLE_SUFFIX = {"fraction_of_pi": "over_pi", "radians": "rad", "degrees": "deg"}
_DISTANCE_NAME = {"diagonal": "distance_over_diagonal", "gu": "distance_gu", "target_radius": "distance_over_radius"}


def action_names(arch: Architecture) -> tuple[str, ...]:
    """Names of the action components: the rotation outputs, then the end unit."""
    return ("yaw",) + (("pitch",) if arch.pitch else ()) + (("roll",) if arch.roll else ()) + ("end",)


def observation_space(scenario: Scenario, arch: Architecture) -> gymnasium.spaces.Box:
    """Box of the sensor inputs: angles in [-1, 1] (signs, or angle / pi), distance and flags in [0, 1];
    continuous angles in radians or degrees and distances on other scales (docs/model.md §10.8)
    widen their bounds: the distance observation never exceeds the box diagonal on its scale."""
    n = scenario.n_inputs
    low = np.array([-1.0, -1.0, -1.0] + [0.0] * (n - 3))
    high = np.ones(n)
    if arch.input == "continuous":
        a = math.pi / angle_divisor(scenario)
        low[:3] = -a
        high[:3] = a
        high[3] = scenario.world.diagonal_gu / distance_divisor(scenario)
    return gymnasium.spaces.Box(low=low, high=high, dtype=np.float64)


def action_space(arch: Architecture) -> gymnasium.spaces.Box:
    """Box [-1, 1]^(n_rot + 1): rotation outputs (times the maximum rotation), then the end unit (> 0 fires)."""
    n = arch.n_rotations + 1
    return gymnasium.spaces.Box(low=-np.ones(n), high=np.ones(n), dtype=np.float64)


def check_actions(actions: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    """``actions`` as float64 of ``shape``, rotation outputs clipped to [-1, 1]; NaN, a wrong shape or
    anything but real numbers (a string, a boolean, a complex number): an error."""
    a = real_array(actions, f"{what}: an action", EnvOptionError)
    if a.shape != shape:
        raise EnvOptionError(f"{what}: action has shape {a.shape}, this env needs {shape} "
                             f"(rotation outputs then the end unit)")
    if not np.isfinite(a).all():
        raise EnvOptionError(f"{what}: action has NaN or infinite components: {a.tolist() if a.size < 20 else '...'}")
    np.clip(a[..., :-1], -1.0, 1.0, out=a[..., :-1])
    return a


def start_from_options(options: dict | None, scenario: Scenario, *, strict: bool = True) -> tuple | None:
    """One episode's start (mav_pos (M, 3), azimuth (M,), target (3,), seed) from reset options, or None.

    An unknown option is an error, or with ``strict=False`` a warning (PettingZoo's
    ``parallel_api_test`` resets with an arbitrary option and expects it to be accepted).
    """
    if not options:
        return None
    unknown = sorted(set(options) - set(START_OPTIONS))
    if unknown:
        msg = (f"unknown reset option(s) {unknown}; the options are: {', '.join(START_OPTIONS)} "
               "(scenario fields are given to the env's constructor)")
        if strict:
            raise EnvOptionError(msg)
        warnings.warn(msg + "; ignored", stacklevel=3)
        options = {k: v for k, v in options.items() if k in START_OPTIONS}
        if not options:
            return None
    M = scenario.team_size
    if "starts" in options:
        st = options["starts"]
        if not isinstance(st, Starts):
            raise EnvOptionError("reset option 'starts' must be a mav.shared.simulate.Starts")
        e = _integer(options.get("epoch", 0), "epoch")
        if not 0 <= e < st.n_epochs:
            raise EnvOptionError(f"reset option epoch {e} out of range: the starts have {st.n_epochs} epochs")
        pos, az, tgt, seed = st.mav_pos[e], st.mav_azimuth_rad[e], st.target_pos[e], st.target_seed[e]
    else:
        need = {"mav_pos", "mav_azimuth_rad", "target_pos"}
        if not need <= set(options):
            raise EnvOptionError(f"reset options need all of {sorted(need)} (target_seed optional) or 'starts'")
        pos, az, tgt = options["mav_pos"], options["mav_azimuth_rad"], options["target_pos"]
        seed = options.get("target_seed", 0)
    pos = np.asarray(pos, dtype=np.float64)
    az = np.asarray(az, dtype=np.float64).reshape(-1)
    tgt = np.asarray(tgt, dtype=np.float64)
    if pos.shape != (M, 3) or az.shape != (M,) or tgt.shape != (3,):
        raise EnvOptionError(f"start shapes: mav_pos {pos.shape}, mav_azimuth_rad {az.shape}, target_pos "
                             f"{tgt.shape}; this scenario needs ({M}, 3), ({M},), (3,)")
    w = scenario.world
    size = np.array([w.size_x_gu, w.size_y_gu, w.size_z_gu])
    for name, v in (("mav_pos", pos), ("target_pos", tgt)):
        if not np.isfinite(v).all() or (v < 0).any() or (v > size).any():
            raise EnvOptionError(f"reset option {name} must lie in the world box [0, {size.tolist()}]")
    if not np.isfinite(az).all():
        raise EnvOptionError("reset option mav_azimuth_rad must be finite")
    seed = _integer(seed, "target_seed")
    if not 0 <= seed < 2**64:
        raise EnvOptionError(f"reset option target_seed must be an integer in [0, 2**64), not {seed}")
    return pos, az, tgt, np.uint64(seed)


def _integer(v: Any, name: str) -> int:
    """A reset option that counts: an int (not a bool, a float such as 1.9, or a string)."""
    if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, np.integer)):
        raise EnvOptionError(f"reset option {name} must be an integer, not {v!r}")
    return int(v)


class EpisodeBatch:
    """N episodes of one scenario (M MAVs each) in arrays, stepped by the kernel's stepper."""

    def __init__(self, scenario: Scenario, arch: Architecture, n: int) -> None:
        self.scenario = scenario
        self.arch = arch
        self.params = K.kernel_params(scenario, arch)
        self.flee_dirs = flee_directions(not arch.pitch)
        p = self.params
        M = scenario.team_size
        self.n, self.m = n, M
        self.n_act = p.n_rot + 1
        # the stepper's packed arrays (``mav.shared.kernel.stepper``), and named views of their slots
        self.mav = np.zeros((n, M, S.F_N))
        self.ep = np.zeros((n, S.E_N))
        self.status = np.zeros((n, S.S_N), dtype=np.int64)
        self.status[:, S.S_DONE] = 1
        self.seed = np.zeros(n, dtype=np.uint64)
        self.obs = np.zeros((n, M, p.n_in))
        self.done = np.zeros(n, dtype=np.bool_)
        self.state = self.mav[:, :, S.F_POS:S.F_POS + 12]  # position, forward, up, right
        self.target = self.ep[:, S.E_TARGET:S.E_TARGET + 3]
        self.fitness = self.ep[:, S.E_FITNESS]
        self.energy, self.d_start, self.d_end, self.d_sensed, self.reward, self.flying, self.ended, self.ending, \
            self.steps = (self.mav[:, :, k] for k in (S.F_ENERGY, S.F_D_START, S.F_D_END, S.F_D_SENSED, S.F_REWARD,
                                                      S.F_FLYING, S.F_ENDED, S.F_ENDING, S.F_STEPS))
        # start conditions waiting for the autoresets of the vector env
        self.pool = Starts(np.zeros((0, M, 3)), np.zeros((0, M)), np.zeros((0, 3)), np.zeros(0, dtype=np.uint64))
        self.pool_next = np.zeros(1, dtype=np.int64)

    def sample(self, rng: np.random.Generator, k: int) -> Starts:
        """``k`` fresh start conditions drawn from ``rng`` (``simulate.sample_starts``)."""
        return sample_starts(self.scenario, self.arch, k, rng)

    def begin(self, n: int, pos, az, tgt, seed) -> None:
        """Start episode ``n`` from one start condition and sense its first step."""
        S.begin(self.params, self.flee_dirs, n, kernel_array(pos), kernel_array(az), kernel_array(tgt),
                np.uint64(seed), self.mav, self.ep, self.status, self.seed, self.obs)

    def step(self, actions: np.ndarray, *, autoreset: bool = False) -> int:
        """One step of all N episodes; actions (N, M, n_rot + 1) already checked. Returns starts used."""
        pool = self.pool
        used = S.step_envs(self.params, self.flee_dirs, actions, autoreset, pool.mav_pos, pool.mav_azimuth_rad,
                           pool.target_pos, pool.target_seed, self.pool_next, self.mav, self.ep, self.status,
                           self.seed, self.obs, self.done)
        return used

    def refill(self, rng: np.random.Generator, need: int) -> None:
        """Make sure at least ``need`` pooled starts wait, drawing fresh ones from ``rng``."""
        left = self.pool.n_epochs - int(self.pool_next[0])
        if left >= need:
            return
        rest = self.pool.subset(slice(int(self.pool_next[0]), None))
        new = self.sample(rng, max(need, 4 * self.n))
        self.pool = Starts(*(np.ascontiguousarray(np.concatenate([a, b])) for a, b in
                             zip((rest.mav_pos, rest.mav_azimuth_rad, rest.target_pos, rest.target_seed),
                                 (new.mav_pos, new.mav_azimuth_rad, new.target_pos, new.target_seed), strict=True)))
        self.pool_next[0] = 0

    def info(self, n: int, m: int = 0) -> dict[str, Any]:
        """The info of MAV m of episode n: ending, distance (GU), steps; d_start and d_end once its part
        ended; fitness and outcome once the episode ended."""
        info: dict[str, Any] = {"ending": K.ENDING_NAMES[int(self.ending[n, m])],
                                "distance": float(self.d_sensed[n, m]), "steps": int(self.steps[n, m])}
        if self.status[n, S.S_DONE] or not self.flying[n, m]:
            info["d_start"] = float(self.d_start[n, m])
            info["d_end"] = float(self.d_end[n, m])
        if self.status[n, S.S_DONE]:
            info["fitness"] = float(self.fitness[n])
            info["outcome"] = OUTCOME_NAMES[int(self.status[n, S.S_OUTCOME])]
        return info


class MavEnvParts:
    """What every mav env is built from (the single-MAV env, the vector env, the team env): a
    scenario of one kind, an architecture, their names, and the batch of N episodes
    (:class:`EpisodeBatch`). Its RNG is Gymnasium's: ``self.np_random``, made lazily and seeded by
    ``reset(seed=...)`` (``gymnasium.Env`` and ``VectorEnv`` own it; the PettingZoo team env takes
    ``gymnasium.Env``'s, :class:`GymnasiumRNG`)."""

    render_modes: tuple[str, ...] = ()
    """The render modes besides None."""

    def _check_render_mode(self, render_mode: str | None) -> None:
        if render_mode is not None and render_mode not in self.render_modes:
            choices = " or ".join(["None", *map(repr, self.render_modes)])
            raise EnvOptionError(f"render_mode {render_mode!r} is not supported (choose {choices})")

    def _build(self, kind: str, arch: int | Architecture | dict, scenario: Scenario | dict | None,
               fields: dict[str, Any], n: int, *, render_mode: str | None = None
               ) -> tuple[gymnasium.spaces.Box, gymnasium.spaces.Box]:
        """Check ``render_mode``; set the scenario, architecture, names and the batch of ``n``
        episodes; return one MAV's (observation, action) spaces."""
        self._check_render_mode(render_mode)
        self.render_mode = render_mode
        self.scenario = make_scenario(kind, scenario, **fields)
        self.arch = make_architecture(arch)
        self.observation_names = observation_names(self.scenario, self.arch)
        self.action_names = action_names(self.arch)
        self._batch = EpisodeBatch(self.scenario, self.arch, n)
        return observation_space(self.scenario, self.arch), action_space(self.arch)


class GymnasiumRNG:
    """``gymnasium.Env``'s RNG for an env whose base has none (PettingZoo's ``ParallelEnv``): its
    ``np_random`` and ``np_random_seed`` properties, and the seeding of its ``reset``."""

    _np_random: np.random.Generator | None = None
    _np_random_seed: int | None = None
    np_random = gymnasium.Env.np_random
    np_random_seed = gymnasium.Env.np_random_seed

    def _seed(self, seed: int | None) -> None:
        """What ``gymnasium.Env.reset(seed=...)`` does: a seed (a non-negative int) starts its stream."""
        gymnasium.Env.reset(self, seed=seed)  # type: ignore[arg-type]

"""One compiled specialisation per kernel path, whatever the caller's arrays: a read-only genome (what
``np.asarray`` of a JAX array, ``np.frombuffer`` or a read-only memmap give), read-only start
conditions, Fortran-ordered or strided inputs reach the kernel as the arrays it was compiled for
(``simulate.kernel_array``), in the empty box and in a city (audit defect 4: minutes of compile)."""

from __future__ import annotations

import numpy as np
import pytest

from mav.shared import kernel as K
from mav.shared.config import Architecture, Scenario
from mav.shared.individual import load_individual
from mav.shared.kernel import batch, lanes
from mav.shared.kernel import stepper as S
from mav.shared.simulate import Starts, sample_starts, simulate


def _read_only(a: np.ndarray) -> np.ndarray:
    b = np.frombuffer(np.ascontiguousarray(a).tobytes(), dtype=a.dtype).reshape(a.shape)
    assert not b.flags.writeable
    return b


def _signatures(scenario: Scenario, arch: Architecture) -> dict:
    p = K.kernel_params(scenario, arch)
    entries = (batch.lanes_entry(scenario.team_size == 1, lanes.kin_code(p), int(p.perturbed)), batch.worker_single,
               batch.worker_team, S.begin, S.step_envs)
    return {f.py_func.__name__: list(f.signatures) for f in entries}


@pytest.mark.parametrize("file", ["static_arch5.json", "city_arch5.json"])
def test_read_only_and_odd_inputs_run_on_the_same_specialisation(file):
    ind = load_individual(f"saved_individuals/{file}")
    sc, arch = ind.experiment.scenario, ind.experiment.architecture
    g = np.asarray(ind.genome, dtype=np.float64)[None, :].repeat(3, axis=0)
    st = sample_starts(sc, arch, 4, np.random.default_rng(0))
    for lane in (True, False):
        first, _ = simulate(g, sc, arch, st, lanes=lane)
        before = _signatures(sc, arch)
        odd = Starts(_read_only(st.mav_pos), np.repeat(st.mav_azimuth_rad, 2, axis=0)[::2],
                     np.asfortranarray(st.target_pos)[:, ::1], _read_only(st.target_seed))
        again, _ = simulate(_read_only(g), sc, arch, odd, lanes=lane)
        assert _signatures(sc, arch) == before
        np.testing.assert_array_equal(again.fitness, first.fitness)


def test_an_env_reset_from_read_only_starts_runs_on_the_same_specialisation():
    from mav.envs import MavEnv

    env = MavEnv(5)
    st = sample_starts(env.unwrapped.scenario, env.unwrapped.arch, 2, np.random.default_rng(1))
    opts = {"mav_pos": st.mav_pos[0], "mav_azimuth_rad": st.mav_azimuth_rad[0], "target_pos": st.target_pos[0]}
    obs, _ = env.reset(options=opts)
    before = list(S.begin.signatures)
    again, _ = env.reset(options={k: _read_only(v) for k, v in opts.items()})
    assert list(S.begin.signatures) == before
    np.testing.assert_array_equal(again, obs)


def test_the_empty_box_and_a_city_are_the_lanes_worker_s_only_two_specialisations():
    """After static, city and read-only calls, the lanes' worker of architecture 5 has one signature
    per world: the empty box's (city None) and the city's (its tuple of read-only arrays). They
    differ by design (issue 21: the main job compiles no city code); nothing else varies."""
    for file in ("static_arch5.json", "city_arch5.json"):
        ind = load_individual(f"saved_individuals/{file}")
        sc, arch = ind.experiment.scenario, ind.experiment.architecture
        g = _read_only(np.asarray(ind.genome, dtype=np.float64)[None, :])
        simulate(g, sc, arch, sample_starts(sc, arch, 2, np.random.default_rng(2)))
    worker = batch.lanes_entry(True, lanes.kin_code(K.kernel_params(sc, arch)), 0)
    assert len({sig[:-1] for sig in worker.signatures}) == 1, worker.signatures
    assert len(worker.signatures) == 2, worker.signatures

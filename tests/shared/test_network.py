"""Architectures, genome layout and the network equations (docs/model.md §4)."""

from __future__ import annotations

import numpy as np
import pytest

from mav.shared import kernel as K
from mav.shared.config import Architecture, Experiment, Scenario
from mav.shared.kernel.fmath import tanh
from mav.shared.network import ReferenceNetwork, genome_length, layout, unpack
from mav.shared.simulate import simulate
from tests.helpers import starts

# docs/model.md §4.1 Table I (19-20 yaw-only) and the docs/model.md §4.4 lengths, written out by hand.
TABLE = {
    1: (False, False, False, "none", 10), 2: (False, False, False, "none", 10),
    3: (True, False, False, "none", 15), 4: (True, False, False, "none", 15),
    5: (True, True, False, "none", 20), 6: (True, True, False, "none", 20),
    7: (False, False, True, "none", 72), 8: (False, False, True, "none", 72),
    9: (True, False, True, "none", 83), 10: (True, False, True, "none", 83),
    11: (True, True, True, "none", 94), 12: (True, True, True, "none", 94),
    13: (False, False, False, "jordan", 12), 14: (False, False, False, "jordan", 12),
    15: (True, False, False, "jordan", 21), 16: (True, False, False, "jordan", 21),
    17: (True, True, False, "jordan", 32), 18: (True, True, False, "jordan", 32),
    19: (False, False, True, "elman", 172), 20: (False, False, True, "elman", 172),
    21: (True, False, True, "elman", 183), 22: (True, False, True, "elman", 183),
    23: (True, True, True, "elman", 194), 24: (True, True, True, "elman", 194),
}


@pytest.mark.parametrize("n", range(1, 25))
def test_architecture_table_and_genome_length(n):
    pitch, roll, hidden, memory, length = TABLE[n]
    a = Architecture.from_number(n)
    assert (a.pitch, a.roll, a.hidden, a.memory_kind) == (pitch, roll, hidden, memory)
    assert a.input == ("discrete" if n % 2 else "continuous")
    assert a.number == n
    assert genome_length(a, 4) == length
    assert Experiment(architecture=a).genome_length == length


def test_team_inputs_lengthen_the_genome():
    """docs/model.md §6.3: two extra inputs; arch 1 has 2 outputs x (6 inputs) + 2 biases."""
    assert genome_length(Architecture.from_number(1), 6) == 14
    assert Experiment(scenario=Scenario(kind="team"), architecture=Architecture.from_number(23)).genome_length == 10 * 16 + 10 + 44


@pytest.mark.parametrize("bad", [0, 25, -1])
def test_unknown_architecture_number(bad):
    with pytest.raises(ValueError, match="unknown architecture"):
        Architecture.from_number(bad)


def test_roll_without_pitch_is_rejected():
    with pytest.raises(ValueError, match="roll must also have pitch"):
        Architecture(pitch=False, roll=True)


def test_layout_is_row_major_inputs_then_memory_then_biases():
    lay = layout(Architecture.from_number(15), 4)  # Jordan, yaw + pitch: 3 outputs x (4 + 2)
    g = np.arange(lay.genome_length, dtype=float)
    p = unpack(g, lay)
    assert p["W"].shape == (3, 6) and p["W"][1, 0] == 6.0 and p["W"][0, 4] == 4.0
    assert list(p["b"]) == [18.0, 19.0, 20.0]
    lay = layout(Architecture.from_number(21), 4)  # Elman: W1 10 x (4 + 10), b1, W2 3 x 10, b2
    p = unpack(np.arange(lay.genome_length, dtype=float), lay)
    assert p["W1"][0, 4] == 4.0 and p["b1"][0] == 140.0 and p["W2"][0, 0] == 150.0 and p["b2"][0] == 180.0


def test_wrong_genome_length_names_both_lengths():
    with pytest.raises(ValueError, match="genome has 7 genes, the architecture needs 20"):
        unpack(np.zeros(7), layout(Architecture.from_number(5), 4))


@pytest.mark.parametrize("n", range(1, 25))
def test_kernel_network_matches_the_reference(n):
    """docs/model.md §4.2-§4.3 over 30 steps of memory, kernel against the numpy reference."""
    arch = Architecture.from_number(n)
    lay = layout(arch, 4)
    rng = np.random.default_rng(n)
    g = rng.uniform(-2, 2, lay.genome_length)
    ref = ReferenceNetwork(g, lay)
    mem = np.zeros(max(lay.n_hidden, lay.n_rot))
    h = np.zeros(max(lay.n_hidden, 1))
    a = np.zeros(lay.n_out)
    for _ in range(30):
        x = rng.uniform(-1, 1, 4)
        w = np.concatenate([x, mem, h, a])
        K.network(g, w, 0, 4, 4 + mem.size, 4 + mem.size + h.size, 4, lay.n_rot, lay.n_hidden, lay.memory)
        mem, a = w[4 : 4 + mem.size], w[4 + mem.size + h.size :]
        rot, end = ref.step(x)
        assert np.allclose([tanh(v) for v in a[: lay.n_rot]], rot, atol=1e-12)
        assert (a[lay.n_rot] > 0) == end


@pytest.mark.parametrize("n", [13, 19, 23])
def test_memory_is_reset_at_every_epoch(n):
    """docs/model.md §4.3: an epoch repeated in one batch plays out identically for memory architectures."""
    arch = Architecture.from_number(n)
    rng = np.random.default_rng(0)
    g = rng.uniform(-1, 1, (1, genome_length(arch, 4)))
    g[0, -1] = -50.0  # the end unit's bias: never fire, fly long
    st = starts([[[500, 300, 200]]] * 3, [[10.0]] * 3, [[500, 300, 1300]] * 3)
    res, rec = simulate(g, Scenario(), arch, st, record=True)
    assert res.length[0, 0] > 50
    assert np.array_equal(rec.mav[0], rec.mav[1]) and np.array_equal(rec.net[0], rec.net[2])
    assert np.array_equal(res.d_end[0, 0], res.d_end[0, 2])

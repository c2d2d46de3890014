"""Shared test helpers: hand-built controllers and start conditions."""

from __future__ import annotations

import math

import numpy as np

from mav.shared.config import Architecture
from mav.shared.network import layout
from mav.shared.simulate import Starts

# Every reading but the default's (docs/model.md §10.8) at once, and the inputs' other units. A
# reading is a constant of the lanes' compiled code: the tests that fly readings on the lanes, the
# scalar drivers and the envs' stepper fly these same two, so the suite compiles each path for them
# once (a reading of its own costs a test 5-10 s of compiling on a fresh cache).
OTHER_READINGS = {"roll_coupling": "shared_limit", "rotation_order": "roll_pitch_yaw", "yaw_axis": "world",
                  "discrete_roll": "levels5"}
OTHER_UNITS = {"angle_scale": "degrees", "distance_scale": "gu", **OTHER_READINGS}


def pursuit_genome(arch: Architecture, n_inputs: int = 4, gain: float = 5.0, fire: bool = True) -> np.ndarray:
    """A hand-designed controller (no hidden layer, no memory): steer towards the target, level the
    wings, fire when within the target radius (discrete distance input)."""
    lay = layout(arch, n_inputs)
    assert lay.n_hidden == 0 and lay.n_mem == 0
    W = np.zeros((lay.n_out, lay.n_in))
    b = np.zeros(lay.n_out)
    W[0, 0] = gain
    if arch.pitch:
        W[1, 1] = gain
    if arch.roll:
        W[2, 2] = -gain
    if fire:
        W[lay.n_rot, 3] = 10.0
        b[lay.n_rot] = -5.0
    else:
        b[lay.n_rot] = -1.0
    return np.concatenate([W.ravel(), b])


def constant_genome(arch: Architecture, n_inputs: int, rotations: tuple[float, ...], fire: bool) -> np.ndarray:
    """A controller whose activations are constant biases: rotation outputs tanh(bias)."""
    lay = layout(arch, n_inputs)
    assert lay.n_hidden == 0 and lay.n_mem == 0
    W = np.zeros((lay.n_out, lay.n_in))
    b = np.zeros(lay.n_out)
    for i, v in enumerate(rotations):
        b[i] = math.atanh(v)
    b[lay.n_rot] = 1.0 if fire else -1.0
    return np.concatenate([W.ravel(), b])


def starts(mav_pos, azimuth_deg, target_pos, seed: int = 0) -> Starts:
    """Hand-built start conditions: mav_pos (E, M, 3), azimuth_deg (E, M), target_pos (E, 3)."""
    mp = np.asarray(mav_pos, dtype=np.float64)
    az = np.radians(np.asarray(azimuth_deg, dtype=np.float64))
    tp = np.asarray(target_pos, dtype=np.float64)
    E = mp.shape[0]
    return Starts(mp, az, tp, (np.arange(E, dtype=np.uint64) + np.uint64(seed)) * np.uint64(7919))


def history_rows(run_dir) -> list[dict]:
    """A run's history.csv as dicts, without the wall time (which differs between equal runs)."""
    import csv
    from pathlib import Path

    with (Path(run_dir) / "history.csv").open() as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r.pop("wall_time_s")
    return rows


def stop_after(n: int):
    """A ``should_stop`` for ``evolve`` that says stop at its n-th call."""
    calls = {"n": 0}

    def stop() -> bool:
        calls["n"] += 1
        return calls["n"] >= n
    return stop

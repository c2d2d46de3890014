"""Recording mode: the per-step state the kernel writes for a replay, and named views of it.

Per MAV per step (``Recording.mav``'s last axis): position, forward, up, energy, flying, distance
at the R_* columns; per step for the target: centre and state (evasive: detected; team: damaged).
Row t holds the state at the start of step t (and the network's inputs and outputs of that step);
the row after the last step holds the final state.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from mav.shared.kernel.fmath import tanh

R_POS, R_FWD, R_UP, R_ENERGY, R_FLYING, R_DIST = 0, 3, 6, 9, 10, 11
N_REC_MAV = 12
N_REC_TARGET = 4


@dataclass(frozen=True)
class Recording:
    """Per-step state of recorded episodes (P*E of them, episode k = p * E + e).

    mav (P*E, M, T+1, N_REC_MAV): position, forward, up, energy, flying, distance (the R_* columns);
    net (P*E, M, T+1, n_in + n_out): inputs, rotation outputs, end unit;
    target (P*E, T+1, N_REC_TARGET): centre and state. Rows past an episode's length are unused.
    The properties are views of these arrays by name.
    """

    mav: np.ndarray
    net: np.ndarray
    target: np.ndarray

    @property
    def pos_world(self) -> np.ndarray:
        """(P*E, M, T+1, 3) MAV positions, GU."""
        return self.mav[..., R_POS : R_POS + 3]

    @property
    def fwd_world(self) -> np.ndarray:
        """(P*E, M, T+1, 3) forward unit vectors."""
        return self.mav[..., R_FWD : R_FWD + 3]

    @property
    def up_world(self) -> np.ndarray:
        """(P*E, M, T+1, 3) up unit vectors."""
        return self.mav[..., R_UP : R_UP + 3]

    @property
    def energy_steps(self) -> np.ndarray:
        """(P*E, M, T+1) energy left, in steps."""
        return self.mav[..., R_ENERGY]

    @property
    def flying(self) -> np.ndarray:
        """(P*E, M, T+1) bool: the MAV was flying at the start of the step."""
        return self.mav[..., R_FLYING] > 0.5

    @property
    def dist_gu(self) -> np.ndarray:
        """(P*E, M, T+1) distance to the target centre, GU."""
        return self.mav[..., R_DIST]

    @property
    def target_pos_world(self) -> np.ndarray:
        """(P*E, T+1, 3) target centre, GU."""
        return self.target[..., :3]

    @property
    def target_state(self) -> np.ndarray:
        """(P*E, T+1) bool: evasive, the target has detected the MAV; team, it is damaged."""
        return self.target[..., 3] > 0.5


def no_recording(team_size: int) -> tuple:
    """What ``run_batch`` passes as ``rec`` when nothing is recorded: arrays of the recording's
    types with no step rows (and one episode), so that the scalar drivers with and without
    recording are one compiled specialisation (``recording`` tells them apart at run time)."""
    return (np.zeros((1, team_size, 0, N_REC_MAV)), np.zeros((1, team_size, 0, 0)), np.zeros((1, 0, N_REC_TARGET)))


@njit(cache=True, forceinline=True, error_model="numpy")
def no_episode_recording(team_size):
    """One episode's ``no_recording`` (the lanes' tail): rows of no steps."""
    return (np.zeros((team_size, 0, N_REC_MAV)), np.zeros((team_size, 0, 0)), np.zeros((0, N_REC_TARGET)))


@njit(cache=True, forceinline=True, error_model="numpy")
def recording(rec):
    """Whether an episode's ``rec`` tuple records (it has step rows)."""
    return rec[2].shape[0] > 0


@njit(cache=True, forceinline=True, error_model="numpy")
def episode_rec(rec, k):
    """Episode k's part of a batch's ``rec`` (its only one when nothing is recorded)."""
    kk = k if rec[2].shape[1] > 0 else 0
    return rec[0][kk], rec[1][kk], rec[2][kk]


@njit(cache=True)
def record_single(rec_mav, rec_net, rec_target, t, px, py, pz, f0, f1, f2, u0, u1, u2, e, alive, d,
                  w, ao, n_in, n_rot, tx, ty, tz, detected):
    """Row t of a one-MAV episode's recording, from the driver's locals."""
    rec_mav[0, t, R_POS] = px
    rec_mav[0, t, R_POS + 1] = py
    rec_mav[0, t, R_POS + 2] = pz
    rec_mav[0, t, R_FWD] = f0
    rec_mav[0, t, R_FWD + 1] = f1
    rec_mav[0, t, R_FWD + 2] = f2
    rec_mav[0, t, R_UP] = u0
    rec_mav[0, t, R_UP + 1] = u1
    rec_mav[0, t, R_UP + 2] = u2
    rec_mav[0, t, R_ENERGY] = e
    rec_mav[0, t, R_FLYING] = 1.0 if alive else 0.0
    rec_mav[0, t, R_DIST] = d
    for i in range(n_in):
        rec_net[0, t, i] = w[i]
    for k in range(n_rot):
        rec_net[0, t, n_in + k] = tanh(w[ao + k])
    rec_net[0, t, n_in + n_rot] = 1.0 if w[ao + n_rot] > 0.0 else 0.0
    rec_target[t, 0] = tx
    rec_target[t, 1] = ty
    rec_target[t, 2] = tz
    rec_target[t, 3] = 1.0 if detected else 0.0


@njit(cache=True, forceinline=True, error_model="numpy")
def record_target(rec_target, t, target, state):
    """Row t of the target's recording."""
    for i in range(3):
        rec_target[t, i] = target[i]
    rec_target[t, 3] = 1.0 if state else 0.0


@njit(cache=True, forceinline=True, error_model="numpy")
def record_mav(rec_mav, rec_net, m, t, state, e, alive, d, w, xo, ao, n_in, n_rot):
    """Row t of MAV m's recording, from its row of the team driver's state."""
    for i in range(9):  # position, forward, up
        rec_mav[m, t, R_POS + i] = state[m, i]
    rec_mav[m, t, R_ENERGY] = e
    rec_mav[m, t, R_FLYING] = 1.0 if alive else 0.0
    rec_mav[m, t, R_DIST] = d
    for i in range(n_in):
        rec_net[m, t, i] = w[xo + i]
    for k in range(n_rot):
        rec_net[m, t, n_in + k] = tanh(w[ao + k])
    rec_net[m, t, n_in + n_rot] = 1.0 if w[ao + n_rot] > 0.0 else 0.0

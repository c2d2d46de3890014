"""An epoch flown again in the 6-DoF flight model, to show beside the kinematic flight
(``mav view --six-dof``, ``mav record --six-dof``; docs/model.md §13).

``fly_replay`` flies each epoch of a replay from the same start (position, heading, target) with
``mav.transfer.fly_epoch`` and keeps its path and bank; the viewers draw the path in its own colour
over the kinematic one, so a user sees where the two part. One MAV, static target (what the 6-DoF
model flies).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from mav.shared.errors import MavError
from mav.viewer.replay import Replay


@dataclass(frozen=True)
class SixDofFlight:
    """One epoch in the 6-DoF model: ``pos_world`` (N, 3) GU, row t after t controller ticks (the
    kinematic model's step t); ``bank_deg`` (N,); how it ended and after how many steps."""

    pos_world: np.ndarray
    bank_deg: np.ndarray
    ending: str
    steps: int

    @property
    def summary(self) -> str:
        return f"6-DoF: {self.ending.replace('_', ' ')} after {self.steps} steps"


def check_flies(exp) -> None:
    """What the 6-DoF model flies (docs/model.md §13): one MAV, the static target, no city."""
    sc = exp.scenario
    if sc.kind != "static" or sc.team_size != 1 or sc.world.city is not None:
        raise MavError(f"--six-dof flies one MAV and the static target in the empty box (docs/model.md §13); "
                       f"this individual flies {sc.describe()}")


def fly_replay(replay: Replay, *, aircraft: str | None = None) -> Replay:
    """``replay`` with every epoch flown in the 6-DoF model (``Replay.six_dof``)."""
    exp = replay.experiment
    sc = exp.scenario
    check_flies(exp)
    from mav.transfer import FdmConfig, fly_epoch  # its errors are MavErrors: one line

    fdm = FdmConfig(aircraft=aircraft) if aircraft is not None else None
    genome = replay.individual.genome_array
    st = replay.starts
    flights = []
    for e in range(st.n_epochs):
        r = fly_epoch(genome, sc, exp.architecture, st.mav_pos[e, 0], float(st.mav_azimuth_rad[e, 0]),
                      st.target_pos[e], fdm=fdm, record=True)
        flights.append(SixDofFlight(pos_world=np.asarray(r.path_gu, dtype=np.float64),
                                    bank_deg=np.asarray(r.bank_deg, dtype=np.float64), ending=r.ending,
                                    steps=int(r.steps)))
    return replace(replay, six_dof=tuple(flights))


def six_dof_summary(replay: Replay) -> str:
    """One line: how the epochs ended in the 6-DoF model ('6-DoF: 2/3 epochs successful; ground 1')."""
    flights = replay.six_dof
    hits = sum(f.ending == "success" for f in flights)
    other: dict[str, int] = {}
    for f in flights:
        if f.ending != "success":
            other[f.ending] = other.get(f.ending, 0) + 1
    rest = "; " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in sorted(other.items())) if other else ""
    return f"6-DoF: {hits}/{len(flights)} epochs successful{rest}"

"""An epoch flown again in the 6-DoF flight model, to show beside the kinematic flight
(``mav view --six-dof``, ``mav record --six-dof``; docs/model.md §13).

``fly_replay`` flies each epoch of a replay from the same start (positions, headings, target) with
``mav.transfer.fly_epoch`` (the static target) or ``fly_team_epoch`` (the team) and keeps the paths
and banks; the viewers draw each path in its own colour over the kinematic ones, so a user sees
where the two part. No city, no evasive target (what the 6-DoF model flies so far).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from mav.shared.errors import MavError
from mav.viewer.replay import Replay


@dataclass(frozen=True)
class SixDofFlight:
    """One epoch in the 6-DoF model: ``pos_world`` (M, N, 3) GU, row t after t controller ticks
    (the kinematic model's step t; a MAV that stopped keeps its last position); ``bank_deg``
    (M, N); each MAV's ending and steps, and the epoch's outcome (``success``, ``fail``,
    ``half_success``) and length (N - 1)."""

    pos_world: np.ndarray
    bank_deg: np.ndarray
    endings: tuple[str, ...]
    steps: tuple[int, ...]
    outcome: str

    @property
    def length(self) -> int:
        return self.pos_world.shape[1] - 1

    @property
    def summary(self) -> str:
        if len(self.endings) == 1:
            return f"6-DoF: {_words(self.endings[0])} after {self.steps[0]} steps"
        mavs = ", ".join(f"MAV {m + 1}: {_words(e)}" for m, e in enumerate(self.endings))
        return f"6-DoF: {_words(self.outcome)} after {self.length} steps ({mavs})"


def _words(name: str) -> str:
    return name.replace("_", " ")


def check_flies(exp) -> None:
    """What the 6-DoF model flies (docs/model.md §13.5, §13.6): one MAV against the static target,
    or the team; no city."""
    sc = exp.scenario
    if sc.kind not in ("static", "team") or sc.world.city is not None:
        raise MavError(f"--six-dof flies the static target and the team in the empty box (docs/model.md §13); "
                       f"this individual flies {sc.describe()}")


def fly_replay(replay: Replay, *, aircraft: str | None = None) -> Replay:
    """``replay`` with every epoch flown in the 6-DoF model (``Replay.six_dof``), at the units that
    make the scenario's kinematic speed the airframe's cruise (``transfer.matched_units``)."""
    exp = replay.experiment
    sc = exp.scenario
    check_flies(exp)
    # the flight model's errors are MavErrors: one line
    from mav.transfer import FdmConfig, fly_epoch, fly_team_epoch, matched_units

    fdm = FdmConfig(aircraft=aircraft) if aircraft is not None else None
    units = matched_units(sc, fdm)
    genome = replay.individual.genome_array
    st = replay.starts
    flights = []
    for e in range(st.n_epochs):
        if sc.kind == "team":
            r = fly_team_epoch(genome, sc, exp.architecture, st.mav_pos[e], st.mav_azimuth_rad[e], st.target_pos[e],
                               units=units, fdm=fdm, record=True)
            flights.append(SixDofFlight(pos_world=r.paths_gu, bank_deg=r.bank_deg, endings=tuple(r.endings),
                                        steps=tuple(r.steps), outcome=r.outcome))
            continue
        r = fly_epoch(genome, sc, exp.architecture, st.mav_pos[e, 0], float(st.mav_azimuth_rad[e, 0]),
                      st.target_pos[e], units=units, fdm=fdm, record=True)
        flights.append(SixDofFlight(pos_world=np.asarray(r.path_gu, dtype=np.float64)[None],
                                    bank_deg=np.asarray(r.bank_deg, dtype=np.float64)[None], endings=(r.ending,),
                                    steps=(int(r.steps),), outcome="success" if r.ending == "success" else "fail"))
    return replace(replay, six_dof=tuple(flights))


def six_dof_summary(replay: Replay) -> str:
    """One line: how the epochs ended in the 6-DoF model ('6-DoF: 2/3 epochs successful; left box 1')."""
    flights = replay.six_dof
    hits = sum(f.outcome == "success" for f in flights)
    other: dict[str, int] = {}
    for f in flights:
        if f.outcome != "success":
            key = f.endings[0] if len(f.endings) == 1 else f.outcome
            other[key] = other.get(key, 0) + 1
    rest = "; " + ", ".join(f"{_words(k)} {v}" for k, v in sorted(other.items())) if other else ""
    return f"6-DoF: {hits}/{len(flights)} epochs successful{rest}"

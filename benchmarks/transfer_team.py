"""A team champion in the kinematic and the 6-DoF model on the same epochs (docs/model.md §13.6).

    python3 benchmarks/transfer_team.py saved_individuals/team_arch1.json [EPOCHS]

Draws EPOCHS (default 200) start conditions with ``sample_starts`` and ``numpy.random.default_rng(1)``,
flies them with the kernel's scalar driver and with ``mav.transfer.fly_team_epoch`` (the defaults,
``matched_units``), prints one JSON line per epoch on stderr as it goes and the summary (successes
with Wilson 95% intervals, the discordant pairs, McNemar's exact p, wall time) on stdout: the
figures of docs/model.md §13.6 (``mav transfer FILE`` flies ``mav evaluate``'s epochs instead).
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from mav.shared.individual import load_individual
from mav.shared.simulate import sample_starts, simulate
from mav.shared.stats import wilson_interval
from mav.transfer.compare import mcnemar_p
from mav.transfer.team import fly_team_epoch, matched_units


def main() -> None:
    path, n = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 200
    ind = load_individual(path)
    exp = ind.experiment
    sc, arch = exp.scenario, exp.architecture
    starts = sample_starts(sc, arch, n, np.random.default_rng(1))
    res = simulate(ind.genome_array[None], sc, arch, starts, lanes=False)
    res = res[0] if isinstance(res, tuple) else res
    units, t0, rows = matched_units(sc), time.perf_counter(), []
    for e in range(n):
        r = fly_team_epoch(ind.genome_array, sc, arch, starts.mav_pos[e], starts.mav_azimuth_rad[e],
                           starts.target_pos[e], units=units)
        rows.append({"epoch": e, "kinematic": ("fail", "half_success", "success")[int(res.outcome[0, e])],
                     "kinematic_steps": int(res.length[0, e]), "six_dof": r.outcome, "six_dof_steps": r.length,
                     "six_dof_endings": r.endings})
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    k = sum(r["kinematic"] == "success" for r in rows)
    s = sum(r["six_dof"] == "success" for r in rows)
    b = sum(r["kinematic"] == "success" and r["six_dof"] != "success" for r in rows)
    c = sum(r["kinematic"] != "success" and r["six_dof"] == "success" for r in rows)
    print(json.dumps({"file": path, "epochs": n, "kinematic_successes": k, "kinematic_ci95": wilson_interval(k, n),
                      "six_dof_successes": s, "six_dof_ci95": wilson_interval(s, n), "only_kinematic": b,
                      "only_six_dof": c, "mcnemar_p": mcnemar_p(b, c), "ratio": s / k if k else None,
                      "wall_s": round(time.perf_counter() - t0, 1)}))


if __name__ == "__main__":
    main()

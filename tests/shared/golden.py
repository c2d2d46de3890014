"""Fixed batches whose results the default readings must reproduce bit for bit (docs/model.md §10.8).

``digest(case, scenario)`` runs one case (seeded random genomes, seeded starts) through
``mav.shared.simulate.simulate`` with recording, and hashes every result array and the recording.
The digests in ``tests/shared/test_readings.py`` were computed by this module on the kernel as it
was before the readings existed, and again when the kernel's transcendental functions became its
own (docs/model.md §12: the results moved by rounding); ``python -m tests.shared.golden`` prints them.
"""

from __future__ import annotations

import hashlib

import numpy as np

from mav.shared.config import Architecture, Scenario
from mav.shared.network import genome_length
from mav.shared.seeding import stream
from mav.shared.simulate import sample_starts, simulate

FIELDS = ("ending", "d_start", "d_end", "steps", "outcome", "length", "hits", "fitness", "successes",
          "half_successes")
CASES = {
    **{f"static{n}": ("static", n) for n in range(1, 25)},
    **{f"evasive{n}": ("evasive", n) for n in (5, 6, 11, 12)},
    **{f"team{n}": ("team", n) for n in (1, 5, 6, 12)},
}
"""Case name -> (scenario kind, architecture number)."""


def genomes(kind: str, n: int) -> np.ndarray:
    """Six genomes: GA-like uniform in +-10, half of them with a quiet end unit (long flights)."""
    arch = Architecture.from_number(n)
    sc = Scenario(kind=kind)
    g = np.random.default_rng(1000 + n).uniform(-10, 10, (6, genome_length(arch, sc.n_inputs)))
    g[3:, -1] = -60.0
    return g


def digest(case: str, scenario: Scenario | None = None) -> str:
    """SHA-256 of the results and the recording of ``case`` under ``scenario`` (default: the kind's)."""
    kind, n = CASES[case]
    sc = scenario if scenario is not None else Scenario(kind=kind)
    arch = Architecture.from_number(n)
    st = sample_starts(sc, arch, 5, stream(77, n))
    res, rec = simulate(genomes(kind, n), sc, arch, st, record=True)
    h = hashlib.sha256()
    for f in FIELDS:
        h.update(np.ascontiguousarray(getattr(res, f)).tobytes())
    for a in (rec.mav, rec.net, rec.target):
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


def individual_digest(path) -> str:
    """SHA-256 of a saved individual's evaluation on its validation set and on 300 fresh epochs
    (seed 5): every epoch's outcome, the endings, agent steps and the mean fitness."""
    from mav.shared.evaluate import evaluate_individual
    from mav.shared.individual import load_individual

    ind = load_individual(path)
    h = hashlib.sha256()
    for ev in (evaluate_individual(ind), evaluate_individual(ind, epochs=300, seed=5)):
        h.update(repr((ev.per_epoch_outcome, sorted(ev.endings.items()), ev.agent_steps, ev.successes,
                       ev.half_successes, float(ev.mean_fitness).hex())).encode())
    return h.hexdigest()


INDIVIDUALS = ("saved_individuals/evasive_third_arch5.json", "saved_individuals/static_arch1.json",
               "saved_individuals/static_arch11.json", "saved_individuals/static_arch5.json",
               "saved_individuals/team_arch1.json", "saved_individuals/team_arch5_cmaes.json",
               "src/mav/shared/data/evolved_evasive_arch5.json", "src/mav/shared/data/evolved_static_arch5.json",
               "src/mav/shared/data/evolved_team_arch1.json", "src/mav/shared/data/evolved_team_arch5.json")
"""The shipped individual files (paths from the repository root), written before the readings."""


if __name__ == "__main__":
    for c in CASES:
        print(f'    "{c}": "{digest(c)}",')
    for f in INDIVIDUALS:
        print(f'    "{f}": "{individual_digest(f)}",')

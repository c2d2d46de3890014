"""Explicit, seeded randomness (SPEC 7; STYLE habit 6).

Every random stream is a pure function of the evolutionary seed, a purpose and an index (for
example the generation), so a resumed run draws exactly what an uninterrupted one draws, and the
checkpoint only needs the seed and the generation to restore every generator.
"""

from __future__ import annotations

import numpy as np

INIT, MUTATION, EPOCHS, VALIDATION, EVALUATION, IMMIGRANTS = 0, 1, 2, 3, 4, 5


def stream(seed: int, purpose: int, *index: int) -> np.random.Generator:
    """The generator for ``purpose`` (INIT, MUTATION, ...) at ``index`` of run ``seed``."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(purpose, *index))))

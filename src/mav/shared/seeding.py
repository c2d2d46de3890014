"""Explicit, seeded randomness (docs/model.md §7; STYLE habit 6).

Every random stream is a pure function of the evolutionary seed, a purpose and an index (for
example the generation), so a resumed run draws exactly what an uninterrupted one draws, and the
checkpoint only needs the seed and the generation to restore every generator.
"""

from __future__ import annotations

import numpy as np

INIT, REPRODUCTION, EPOCHS, VALIDATION, EVALUATION, OPTIMIZER_NOISE = 0, 1, 2, 3, 4, 5
"""Purposes: initial genomes; mutations then immigrants of a generation; a generation's epochs;
the run's validation set; fresh epochs for ``mav evaluate --seed``; the normal draws of CMA-ES and
OpenAI-ES (mav.evolver.optimizers)."""


def stream(seed: int, purpose: int, *index: int) -> np.random.Generator:
    """The generator for ``purpose`` (INIT, REPRODUCTION, ...) at ``index`` of run ``seed``."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed, spawn_key=(purpose, *index))))


def block_size(per_generation: int, limit: int = 64, budget: int = 1 << 20) -> int:
    """Generations per block: at most ``limit``, and at most ``budget`` values per block."""
    return max(1, min(limit, budget // max(per_generation, 1)))


class BlockUniforms:
    """Uniform [0, 1) draws for consecutive generations, made a block of generations at a time.

    Row g is a pure function of (seed, purpose, g // block, g % block): the same whether it is
    read in a long run, after a resume, or alone. One generator per block instead of one per
    generation keeps the per-generation cost of randomness out of the evolution loop.
    """

    def __init__(self, seed: int, purpose: int, per_generation: int) -> None:
        self.seed, self.purpose, self.n = seed, purpose, per_generation
        self.block = block_size(per_generation)
        self._index = -1
        self._data = np.empty((0, per_generation))

    def row(self, generation: int) -> np.ndarray:
        """The draws of ``generation`` (per_generation,)."""
        b, k = divmod(generation, self.block)
        if b != self._index:
            self._data = stream(self.seed, self.purpose, b).random((self.block, self.n))
            self._index = b
        return self._data[k]

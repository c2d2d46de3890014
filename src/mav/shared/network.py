"""Controllers: genome layout and a readable reference of the network equations (docs/model.md §4).

The compiled kernel (``mav.shared.kernel``) evaluates the same equations; tests hold the two equal.

Genome layout (docs/model.md §4.4), a flat float64 vector:
- no hidden layer: W (n_out x (n_in + n_mem)) row-major, then b (n_out);
  n_mem = n_rot for Jordan memory, else 0.
- hidden layer: W1 (H x (n_in + n_mem)) row-major, then b1 (H), then W2 (n_out x H), then b2 (n_out);
  n_mem = H for Elman memory, else 0.
Within a row, input columns come first, then memory columns. n_out = n_rot + 1 (the end unit last).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mav.shared.config import Architecture

# Codes passed to the kernel.
MEMORY_NONE, MEMORY_JORDAN, MEMORY_ELMAN = 0, 1, 2


@dataclass(frozen=True)
class Layout:
    """Sizes of a network, as the kernel needs them."""

    n_in: int
    n_rot: int
    n_hidden: int  # 0 without a hidden layer
    memory: int  # MEMORY_* code
    discrete: bool

    @property
    def n_out(self) -> int:
        return self.n_rot + 1

    @property
    def n_mem(self) -> int:
        """Memory columns of the first layer."""
        if self.memory == MEMORY_JORDAN:
            return self.n_rot
        if self.memory == MEMORY_ELMAN:
            return self.n_hidden
        return 0

    @property
    def genome_length(self) -> int:
        cols = self.n_in + self.n_mem
        if self.n_hidden:
            return self.n_hidden * cols + self.n_hidden + self.n_out * self.n_hidden + self.n_out
        return self.n_out * cols + self.n_out


def layout(arch: Architecture, n_inputs: int) -> Layout:
    """The layout of ``arch`` with ``n_inputs`` sensor inputs (4, or 6 in the team scenario)."""
    memory = {"none": MEMORY_NONE, "jordan": MEMORY_JORDAN, "elman": MEMORY_ELMAN}[arch.memory_kind]
    return Layout(
        n_in=n_inputs,
        n_rot=arch.n_rotations,
        n_hidden=arch.hidden_units if arch.hidden else 0,
        memory=memory,
        discrete=arch.input == "discrete",
    )


def genome_length(arch: Architecture, n_inputs: int) -> int:
    """Genes of ``arch`` with ``n_inputs`` inputs (docs/model.md §4.4)."""
    return layout(arch, n_inputs).genome_length


def unpack(genome: np.ndarray, lay: Layout) -> dict[str, np.ndarray]:
    """Split a genome (G,) into named weight matrices and bias vectors (docs/model.md §4.4)."""
    g = np.asarray(genome, dtype=np.float64)
    if g.shape != (lay.genome_length,):
        raise ValueError(f"genome has {g.size} genes, the architecture needs {lay.genome_length}")
    cols = lay.n_in + lay.n_mem
    out: dict[str, np.ndarray] = {}
    i = 0

    def take(name: str, shape: tuple[int, ...]) -> None:
        nonlocal i
        n = int(np.prod(shape))
        out[name] = g[i : i + n].reshape(shape)
        i += n

    if lay.n_hidden:
        take("W1", (lay.n_hidden, cols))
        take("b1", (lay.n_hidden,))
        take("W2", (lay.n_out, lay.n_hidden))
        take("b2", (lay.n_out,))
    else:
        take("W", (lay.n_out, cols))
        take("b", (lay.n_out,))
    return out


def _tanh(v: np.ndarray) -> np.ndarray:
    """The kernel's tanh (docs/model.md §12) on each element of v."""
    from mav.shared.kernel import fmath  # here: the kernel's parameters import this module

    tanh = getattr(fmath.tanh, "py_func", fmath.tanh)  # as plain Python: the same bits
    return np.array([tanh(float(x)) for x in v], dtype=np.float64)


class ReferenceNetwork:
    """A plain numpy network, one step at a time: the readable reference of docs/model.md §4.2-§4.3
    (its tanh the kernel's, docs/model.md §12)."""

    def __init__(self, genome: np.ndarray, lay: Layout) -> None:
        self.lay = lay
        self.p = unpack(genome, lay)
        self.reset()

    def reset(self) -> None:
        """Memory starts at 0 at every epoch (docs/model.md §4.3)."""
        self.memory = np.zeros(self.lay.n_mem)

    def step(self, x: np.ndarray) -> tuple[np.ndarray, bool]:
        """Rotation outputs (n_rot,) in [-1, 1] and the end unit, for inputs x (n_in,)."""
        lay, p = self.lay, self.p
        z = np.concatenate([np.asarray(x, dtype=np.float64), self.memory])
        if lay.n_hidden:
            h = _tanh(p["W1"] @ z + p["b1"])
            a = p["W2"] @ h + p["b2"]
            if lay.memory == MEMORY_ELMAN:
                self.memory = h
        else:
            a = p["W"] @ z + p["b"]
        rot = _tanh(a[: lay.n_rot])
        if lay.memory == MEMORY_JORDAN:
            self.memory = rot
        return rot, bool(a[lay.n_rot] > 0)

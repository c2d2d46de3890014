"""The viewer's exports are written through the shared atomic writer (see mav.shared.files)."""

from __future__ import annotations

from mav.shared.files import atomic_output, atomic_write_bytes, atomic_write_text

write_text_atomic = atomic_write_text

__all__ = ["atomic_output", "atomic_write_bytes", "atomic_write_text", "write_text_atomic"]

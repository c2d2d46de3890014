"""numba's on-disk cache for the kernel package, invalidated by a change to any of its files.

numba stamps a cached function with its own source file only, and compiles the code of every
njit function it calls into it: after an edit of ``step.py``, ``run_batch`` (in ``batch.py``)
would load its stale machine code from the cache. The locator below adds one stamp of the whole
package (a hash of every ``kernel/*.py``) to the stamp of each function defined here, so an edit
anywhere in the package recompiles the kernel. It wraps numba's own locators (the cache stays in
``NUMBA_CACHE_DIR`` or ``__pycache__`` as usual) and is registered before any kernel module is
compiled (on import, first thing in ``kernel/__init__.py``).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from numba.core import caching

HERE = Path(__file__).resolve().parent


def package_stamp(folder: Path = HERE) -> str:
    """sha256 over the names and contents of the ``*.py`` files in ``folder``."""
    h = hashlib.sha256()
    for path in sorted(folder.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()


_STAMP = package_stamp()


class PackageCacheLocator(caching._CacheLocator):
    """numba's locator for a kernel function, with the package's stamp added to the file's."""

    def __init__(self, inner: caching._CacheLocator):
        self._inner = inner

    def ensure_cache_path(self):
        self._inner.ensure_cache_path()

    def get_cache_path(self):
        return self._inner.get_cache_path()

    def get_source_stamp(self):
        return self._inner.get_source_stamp(), _STAMP

    def get_disambiguator(self):
        return self._inner.get_disambiguator()

    @classmethod
    def from_function(cls, py_func, py_file):
        if Path(py_file).resolve().parent != HERE:
            return None
        for inner_cls in caching.CacheImpl._locator_classes:
            if inner_cls is not cls:
                inner = inner_cls.from_function(py_func, py_file)
                if inner is not None:
                    return cls(inner)
        return None


def register() -> None:
    """Put ``PackageCacheLocator`` first among numba's locators (once)."""
    classes = caching.CacheImpl._locator_classes
    if PackageCacheLocator not in classes:
        classes.insert(0, PackageCacheLocator)


register()

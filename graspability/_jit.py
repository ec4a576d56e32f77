"""numba for the engine's kernels, with its CPU target started without ``scipy.linalg``.

numba's CPU target, on its first compile or cache load, imports ``numba.np.arraymath``, whose
import runs ``import scipy.linalg.cython_blas`` only to set one flag (use BLAS in the jitted
``np.convolve``/``np.correlate``). Importing ``scipy.linalg`` costs about 0.3 s of CPU (its
array-API layer clones numpy and touches ``numpy.f2py``), the largest single part of the
first map in a new process, and no kernel here needs it. So the kernel modules take ``njit``
from here, and this module imports ``numba.np.arraymath`` once with ``scipy.linalg`` held back
for this thread: the flag is False, the jitted ``np.convolve``/``np.correlate`` use their loop
(none of our kernels calls them), and everything else is unchanged: numba's linear algebra
still imports scipy when a kernel using it is compiled, and other threads import as usual.
"""

from __future__ import annotations

import importlib.abc
import sys
import threading
from collections.abc import Sequence
from importlib.machinery import ModuleSpec
from types import ModuleType

import numba
from numba import njit, prange

__all__ = ["njit", "numba", "prange"]


class _HoldBackScipyLinalg(importlib.abc.MetaPathFinder):
    """Fails ``import scipy.linalg`` in the thread that installed it, finds nothing else."""

    def __init__(self) -> None:
        self._thread = threading.get_ident()

    def find_spec(self, fullname: str, path: Sequence[str] | None,
                  target: ModuleType | None = None) -> ModuleSpec | None:
        if fullname == "scipy.linalg" and threading.get_ident() == self._thread:
            raise ImportError("scipy.linalg held back while numba's CPU target starts")
        return None


def _start_arraymath_without_scipy() -> None:
    if "numba.np.arraymath" in sys.modules or "scipy.linalg" in sys.modules:
        return  # already paid for, or nothing to save
    finder = _HoldBackScipyLinalg()
    sys.meta_path.insert(0, finder)
    try:
        import numba.np.arraymath  # noqa: F401, PLC0415 - the import is the point
    finally:
        sys.meta_path.remove(finder)


_start_arraymath_without_scipy()

"""numba for the engine's kernels, loaded from numba's on-disk cache without starting the whole
CPU target.

A kernel loaded from numba's cache is finished machine code: it needs the NRT (numba's runtime:
allocation, reference counts) and the modules its environments name, nothing else. But numba's
``FunctionCache.load_overload`` first calls ``target_context.refresh()``, which imports and
installs every typing and lowering registry numba has (random generators, typed containers,
jitclass, datetime, polynomials, ~60 modules): what a *compile* needs. For a load it was about
0.2-0.3 s of CPU of the first map in a new process (whole ``limbero score`` of the 2 mm test
field: 1.52 -> 1.22 s CPU on this host). So the kernels take ``njit`` from here: numba's
``njit`` with a cache whose load initialises only the NRT. On a cache miss nothing changes:
numba compiles as usual, and its compiler refreshes the target itself before it types anything
(``numba.core.compiler.CompilerBase``). The cache's files, index and keys are numba's own: an
entry is used only for the same source bytes, numba and Python, and the same CPU name and
feature string (``codegen.magic_tuple()``), so a cache written on another CPU (another model,
with or without AVX-512) is recompiled for this one, never run. Where it lives is numba's
choice too: ``NUMBA_CACHE_DIR`` if set, else the package's ``__pycache__`` if writable, else
the user's cache directory (``$XDG_CACHE_HOME/numba``, ``~/.cache/numba``).

scipy.linalg: numba's ``numba.np.arraymath`` (imported by a compile's refresh, and by a cache
load, whose environments name it) runs ``import scipy.linalg.cython_blas`` only to set one
flag (use BLAS in the jitted ``np.convolve``/``np.correlate``). Importing ``scipy.linalg``
costs about 0.3 s of CPU (its array-API layer clones numpy and touches ``numpy.f2py``) and no
kernel here needs it. So loads and compiles import it with ``scipy.linalg`` held back for this
thread: the flag is False, the jitted ``np.convolve``/``np.correlate`` use their loop (none of
our kernels calls them), and everything else is unchanged: numba's linear algebra still
imports scipy when a kernel using it is compiled, and other threads import as usual.
"""

from __future__ import annotations

import contextlib
import importlib.abc
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from importlib.machinery import ModuleSpec
from types import ModuleType
from typing import Any

import numba
from numba import prange
from numba.core.caching import FunctionCache
from numba.core.runtime import nrt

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


@contextlib.contextmanager
def _scipy_linalg_held_back() -> Iterator[None]:
    """While the block runs, ``import scipy.linalg`` fails in this thread (if not loaded)."""
    if "scipy.linalg" in sys.modules:
        yield  # already paid for: nothing to save
        return
    finder = _HoldBackScipyLinalg()
    sys.meta_path.insert(0, finder)
    try:
        yield
    finally:
        sys.meta_path.remove(finder)


class _LoadOnlyWhatRunsCache(FunctionCache):  # type: ignore[misc]
    """numba's per-function cache; a load initialises the NRT, not the whole CPU target."""

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        """The cached compile result for ``sig``, or None (then numba compiles)."""
        nrt.rtsys.initialize(target_context)  # what loaded machine code links against
        loaded = None
        # the cached environments name the modules of inlined numba overloads, which the load
        # imports (numba.np.arraymath among them)
        with _scipy_linalg_held_back(), self._guard_against_spurious_io_errors():
            loaded = self._load_overload(sig, target_context)
        if loaded is None:  # a compile follows, and with it the target's refresh
            with _scipy_linalg_held_back():
                import numba.np.arraymath  # noqa: F401, PLC0415 - the import is the point
        return loaded


# The two private steps of numba's ``Cache.load_overload`` this cache reuses (numba 0.68/0.69,
# pinned in pyproject.toml); without them the kernels keep numba's own cache, unchanged.
_LOAD_HOOKS_PRESENT = all(
    hasattr(FunctionCache, name) for name in ("_load_overload", "_guard_against_spurious_io_errors")
)


def njit(**options: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit(**options)``; with ``cache=True`` the cache loads as described above."""

    def decorate(func: Callable[..., Any]) -> Any:
        dispatcher = numba.njit(**options)(func)
        if options.get("cache") and _LOAD_HOOKS_PRESENT:
            dispatcher._cache = _LoadOnlyWhatRunsCache(dispatcher.py_func)
        return dispatcher

    return decorate

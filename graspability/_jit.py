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

What is left of a load was then, for the seven kernels of a map (2 mm test field, idle host,
CPU): ~0.05-0.09 s importing the modules that the cached environments name, ~0.025-0.03 s
compiling the NRT's own functions, ~0.03 s parsing and linking the seven libraries. Two steps
here cut the first two:

- Environments: each compiled function (numba's inlined array and list overloads among them)
  has an environment holding its module's globals and its constants. numba rebuilds one by
  importing that module (``numba.np.arrayobj``, ``numba.np.arraymath``,
  ``numba.cpython.listobj`` and what they import). Only object-mode code reads the globals
  (``numba.core.pylowering``) and every kernel here is nopython, so a load gives a module not
  imported yet a dict that names it (:func:`_rebuild_env_sparing_imports`); the constants are
  restored as numba restores them. The one side effect of those imports that machine code can
  depend on, symbols put into LLVM's table at import, belongs to ``numba.cpython.hashing`` (the
  interpreter's hash secret, read by the string hash): a load imports that module (tests:
  ``test_kernel_cache.py``, a cached kernel hashing a string). A compile imports everything as
  before.
- The NRT: numba builds its runtime's functions (atomic reference counts, a memory block's data
  pointer) as LLVM IR and compiles them in every new process. A load keeps their machine code
  beside the kernels' (:func:`_runtime_library`), keyed by that IR text, the CPU, the
  optimisation level and the numba and llvmlite versions.

scipy.linalg: numba's ``numba.np.arraymath`` (imported by a compile's refresh) runs
``import scipy.linalg.cython_blas`` only to set one flag (use BLAS in the jitted
``np.convolve``/``np.correlate``). Importing ``scipy.linalg`` costs about 0.3 s of CPU (its
array-API layer clones numpy and touches ``numpy.f2py``) and no kernel here needs it. So loads
and compiles import it with ``scipy.linalg`` held back for this thread: the flag is False, the
jitted ``np.convolve``/``np.correlate`` use their loop (none of our kernels calls them), and
everything else is unchanged: numba's linear algebra still imports scipy when a kernel using it
is compiled, and other threads import as usual.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.abc
import os
import pickle
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from importlib.machinery import ModuleSpec
from types import ModuleType
from typing import Any

import llvmlite
import numba
from numba import prange
from numba.core import config
from numba.core.caching import FunctionCache, IndexDataCacheFile
from numba.core.environment import Environment, lookup_environment
from numba.core.runtime import nrt, nrtdynmod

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


def _rebuild_env_sparing_imports(modname: str, consts: list[Any], env_name: str) -> Any:
    """numba's ``environment._rebuild_env``, without importing a module not imported yet.

    An environment holds the globals of the module that defined a function, and its constants.
    Only object-mode code reads the globals (``numba.core.pylowering``); these kernels are
    nopython, so a module not yet imported (numba's own array and list overloads) gets a dict
    that names it instead: the constants are restored as numba restores them, and saving the
    environment again (``Environment.__reduce__``) gives the same module name.
    """
    env = lookup_environment(env_name)
    if env is not None:
        return env
    module = sys.modules.get(modname)
    env = Environment(module.__dict__ if module is not None else {"__name__": modname})
    env.consts[:] = consts
    env.env_name = env_name
    Environment._memo[env_name] = env
    return env


class _SparingImportsUnpickler(pickle.Unpickler):
    """Unpickles a cache entry as numba does, its environments by the function above."""

    def find_class(self, module: str, name: str) -> Any:
        """The global ``module.name``; numba's environment rebuild is replaced."""
        if (module, name) == ("numba.core.environment", "_rebuild_env"):
            return _rebuild_env_sparing_imports
        return super().find_class(module, name)


class _SparingImportsCacheFile(IndexDataCacheFile):  # type: ignore[misc]
    """numba's index and data files; a data file is read by ``_SparingImportsUnpickler``."""

    def _load_data(self, name: str) -> Any:
        with open(self._data_path(name), "rb") as data:
            return _SparingImportsUnpickler(data).load()


def _runtime_library(target_context: Any, cache_dir: str) -> Any:
    """numba's ``nrtdynmod.compile_nrt_functions``, its machine code kept in ``cache_dir``.

    The NRT's own functions (atomic reference counts, the data pointer of a memory block) are
    LLVM IR that numba builds and compiles in every new process. The file is keyed by that IR
    text, the CPU (``codegen.magic_tuple()``), the optimisation settings (level, loop and SLP
    vectorisation) and the numba and llvmlite versions: the same inputs compile to the same
    code, and any other key compiles (and writes its own file).
    """
    ir_module, library = nrtdynmod.create_nrt_module(target_context)
    codegen = target_context.codegen()
    passes = tuple(repr(getattr(config, name, None))
                   for name in ("OPT", "LOOP_VECTORIZE", "SLP_VECTORIZE"))
    key = (numba.__version__, llvmlite.__version__, repr(codegen.magic_tuple()), passes,
           str(ir_module))
    digest = hashlib.sha256(repr(key).encode()).hexdigest()[:24]
    path = os.path.join(cache_dir, f"numba_runtime.{digest}.nbo")
    try:
        with open(path, "rb") as stored:
            stored_key, state = pickle.load(stored)
    except (OSError, EOFError, pickle.UnpicklingError, ValueError, TypeError):
        stored_key = state = None
    if stored_key == key:
        return codegen.unserialize_library(state)
    library.enable_object_caching()
    library.add_ir_module(ir_module)
    library.finalize()
    with contextlib.suppress(OSError):  # a cache that cannot be written compiles next time
        os.makedirs(cache_dir, exist_ok=True)
        handle, temporary = tempfile.mkstemp(dir=cache_dir, prefix=".numba_runtime.")
        try:
            with os.fdopen(handle, "wb") as out:
                pickle.dump((key, library.serialize_using_object_code()), out, protocol=-1)
            os.replace(temporary, path)  # whole or not at all, for a process reading it
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(temporary)
    return library


@contextlib.contextmanager
def _runtime_from(cache_dir: str) -> Iterator[None]:
    """While the block runs, numba's runtime compiles through ``_runtime_library``.

    Called under numba's compiler lock, which ``rtsys.initialize`` (the one caller of
    ``compile_nrt_functions``) takes too.
    """
    compile_nrt_functions = nrtdynmod.compile_nrt_functions
    nrtdynmod.compile_nrt_functions = lambda ctx: _runtime_library(ctx, cache_dir)
    try:
        yield
    finally:
        nrtdynmod.compile_nrt_functions = compile_nrt_functions


class _LoadOnlyWhatRunsCache(FunctionCache):  # type: ignore[misc]
    """numba's per-function cache; a load initialises the NRT, not the whole CPU target."""

    def __init__(self, py_func: Callable[..., Any]) -> None:
        super().__init__(py_func)
        self._cache_file = _SparingImportsCacheFile(
            cache_path=self._cache_path, filename_base=self._impl.filename_base,
            source_stamp=self._impl.locator.get_source_stamp())

    def load_overload(self, sig: Any, target_context: Any) -> Any:
        """The cached compile result for ``sig``, or None (then numba compiles)."""
        with _runtime_from(self._cache_path):  # what loaded machine code links against
            nrt.rtsys.initialize(target_context)
        # the one numba module whose import puts symbols that compiled code may read into
        # LLVM's symbol table (the hash secret, for hashing strings); the NRT's, the C
        # helpers' and the parallel layer's come with the runtime, the context and the
        # parallel kernels' own reload step
        import numba.cpython.hashing  # noqa: F401, PLC0415 - the import is the point
        loaded = None
        with _scipy_linalg_held_back(), self._guard_against_spurious_io_errors():
            loaded = self._load_overload(sig, target_context)
        if loaded is None:  # a compile follows, and with it the target's refresh
            with _scipy_linalg_held_back():
                import numba.np.arraymath  # noqa: F401, PLC0415 - the import is the point
        return loaded


# The private steps of numba's ``Cache.load_overload`` and ``IndexDataCacheFile.load`` this cache
# reuses (numba 0.68/0.69, pinned in pyproject.toml); without them the kernels keep numba's own
# cache, unchanged.
_LOAD_HOOKS_PRESENT = (
    all(hasattr(FunctionCache, name)
        for name in ("_load_overload", "_guard_against_spurious_io_errors"))
    and all(hasattr(IndexDataCacheFile, name) for name in ("_load_data", "_data_path"))
    and all(hasattr(nrtdynmod, name) for name in ("create_nrt_module", "compile_nrt_functions"))
)


def njit(**options: Any) -> Callable[[Callable[..., Any]], Any]:
    """``numba.njit(**options)``; with ``cache=True`` the cache loads as described above."""

    def decorate(func: Callable[..., Any]) -> Any:
        if not (options.get("cache") and _LOAD_HOOKS_PRESENT):
            return numba.njit(**options)(func)
        # numba's cache=True would build a FunctionCache (its locator probes the directories)
        # only for this one to replace it: the dispatcher gets this cache alone
        dispatcher = numba.njit(**{**options, "cache": False})(func)
        if hasattr(dispatcher, "enable_caching"):  # not NUMBA_DISABLE_JIT's plain function
            dispatcher._cache = _LoadOnlyWhatRunsCache(dispatcher.py_func)
        return dispatcher

    return decorate

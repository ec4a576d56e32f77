"""A disk cache for generated point clouds (the synthetic test field), keyed on code and inputs.

Building the test field costs ~1.7 s (open3d's import and the ray casting), and every
``limbero demo``, simulated server and test run builds the same bytes again. The cache keeps one
``.npy`` per (generator source, arguments) under ``$LIMBERO_CACHE_DIR``, else
``$XDG_CACHE_HOME/limbero``, else ``~/.cache/limbero``. The key hashes the whole source of the
generating module, so any change to the generator (not only to the one function, which is all
``joblib.Memory`` would hash) makes a new entry. A missing, unreadable or malformed entry is
rebuilt; a cache directory that cannot be written is skipped. Writes go to a temporary file
renamed into place, so two processes building at once both leave a whole file.
"""

from __future__ import annotations

import contextlib
import hashlib
import logging
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

import numpy as np

logger = logging.getLogger(__name__)


def cache_dir() -> Path:
    """Where generated clouds are kept (see the module docstring)."""
    explicit = os.environ.get("LIMBERO_CACHE_DIR")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "limbero"


def cache_key(module: ModuleType, name: str, arguments: tuple[object, ...]) -> str:
    """A file name for ``name(*arguments)`` built by the code of ``module``."""
    source = Path(str(module.__file__)).read_bytes()
    digest = hashlib.sha256(source + repr((name, arguments)).encode()).hexdigest()[:24]
    return f"{name}-{digest}.npy"


def cached_points(key: str, build: Callable[[], np.ndarray]) -> np.ndarray:
    """The (N, 3) float32 cloud stored under ``key``, or ``build()`` (then stored)."""
    path = cache_dir() / key
    try:
        points = np.load(path, allow_pickle=False)
        if points.ndim == 2 and points.shape[1] == 3 and points.dtype == np.float32:
            return np.ascontiguousarray(points)
        logger.warning("cached cloud %s has shape %s %s; rebuilding", path, points.shape,
                       points.dtype)
    except FileNotFoundError:
        pass
    except (OSError, ValueError) as exc:
        logger.warning("cached cloud %s unreadable (%s); rebuilding", path, exc)
    points = build()
    temporary: str | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".tmp", delete=False) as f:
            temporary = f.name
            np.save(f, points, allow_pickle=False)
        os.replace(temporary, path)
    except OSError as exc:
        logger.debug("cloud not cached in %s: %s", path.parent, exc)
        if temporary is not None:
            with contextlib.suppress(OSError):
                os.unlink(temporary)
    return points

"""numba's on-disk kernel cache: where it lives, when an entry is used, and that it never changes
a score (``graspability/_jit.py``).

Each case runs fresh interpreters with a cache directory of its own, so what they see does not
depend on the state of the tree's ``__pycache__``. Compiles are slow (every kernel: ~13 s of
CPU), so only one case compiles the whole engine; the others compile the clustering kernel
alone. No time is asserted here (``bench/scoring.py`` prints the cold and warm figures).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import graspability as g

REPO = Path(__file__).resolve().parents[2]

_KERNELS = ("_cluster", "_delaunay", "_triangle_fill", "_window_counts")

# The kernels' cache statistics, and which numba modules the process loaded.
_REPORT = """
import json, sys
import numba
import graspability
from numba.core import codegen
compiled_libraries = []
_finalize = codegen.CPUCodeLibrary.finalize
def _counting_finalize(self):
    compiled_libraries.append(self.name)  # LLVM optimises and compiles this library now
    return _finalize(self)
codegen.CPUCodeLibrary.finalize = _counting_finalize
def kernel_stats():
    hits = misses = 0
    paths = set()
    for name in KERNELS:
        module = sys.modules.get("graspability." + name)
        for value in (vars(module) if module is not None else {}).values():
            if isinstance(value, numba.core.registry.CPUDispatcher):
                hits += sum(value.stats.cache_hits.values())
                misses += sum(value.stats.cache_misses.values())
                if value.stats.cache_hits or value.stats.cache_misses:
                    paths.add(value.stats.cache_path)
    return {"hits": hits, "misses": misses, "cache_paths": sorted(paths),
            "typed_containers_loaded": "numba.typed.typeddict" in sys.modules,
            "array_overloads_loaded": [m for m in ("numba.np.arrayobj", "numba.np.arraymath",
                                                   "numba.cpython.listobj") if m in sys.modules],
            "scipy_linalg_loaded": "scipy.linalg" in sys.modules,
            "compiled_libraries": compiled_libraries,
            "engine_file": graspability.__file__}
"""

_MAP_DIGEST = """
import hashlib
import numpy as np
import graspability as g
def map_digest():
    x = np.arange(0.0, 0.4, 0.005)
    gx, gy = np.meshgrid(x, x)
    gz = 0.015 * np.sin(40 * gx) * np.cos(35 * gy)
    points = np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()])
    scored = g.assess(points, g.load_gripper("limbero"), g.MatchingSettings(voxel_size_m=0.004))
    digest = hashlib.sha256()
    for array in (scored.ijk, scored.score, scored.score_float, scored.points_plane,
                  scored.graspable, scored.clusters_plane):
        digest.update(np.ascontiguousarray(array).tobytes())
    return digest.hexdigest(), scored.counts["graspable"]
"""
"""A small ridge field scored at 4 mm and the SHA-256 of everything the map holds: run in a
child (``_MAP``) and in this process (``_digest_here``), one source for both."""

_MAP = _REPORT + _MAP_DIGEST + """
digest, graspable = map_digest()
print(json.dumps({"digest": digest, "graspable": graspable, **kernel_stats()}))
"""

_CLUSTERS = _REPORT + """
import numpy as np
from graspability._cluster import euclidean_clusters
points = np.random.default_rng(7).uniform(0.0, 0.2, (400, 3)).astype(np.float32)
clusters = euclidean_clusters(points, 0.012)
print(json.dumps({"labels": clusters.labels.tolist(), **kernel_stats()}))
"""


def _digest_here() -> str:
    """The same map in this process (the tree's own cache, whatever its state)."""
    namespace: dict[str, object] = {}
    exec(_MAP_DIGEST, namespace)  # noqa: S102 - the module's own source, shared with _MAP
    map_digest = namespace["map_digest"]
    assert callable(map_digest)
    digest, _ = map_digest()
    return str(digest)


def _run(code: str, *, pythonpath: Path = REPO, **env: str | None) -> dict[str, object]:
    """Run ``code`` in a fresh interpreter with ``env`` changes (None removes a variable)."""
    environ = dict(os.environ)
    environ["PYTHONPATH"] = os.pathsep.join([str(pythonpath), environ.get("PYTHONPATH", "")])
    for key, value in env.items():
        if value is None:
            environ.pop(key, None)
        else:
            environ[key] = value
    done = subprocess.run([sys.executable, "-c", f"KERNELS = {_KERNELS!r}\n" + code],
                          capture_output=True, text=True, timeout=900, env=environ, check=False,
                          cwd=pythonpath)
    assert done.returncode == 0, done.stderr[-3000:]
    result: dict[str, object] = json.loads(done.stdout.strip().splitlines()[-1])
    return result


@pytest.mark.slow
def test_a_cold_kernel_cache_and_a_warm_one_give_the_same_map(tmp_path: Path) -> None:
    cache = tmp_path / "numba-cache"
    cold = _run(_MAP, NUMBA_CACHE_DIR=str(cache))
    warm = _run(_MAP, NUMBA_CACHE_DIR=str(cache))
    # the first process compiled every kernel into the given directory, the second used them all
    assert cold["misses"] and not cold["hits"]
    assert warm["hits"] and not warm["misses"]
    assert all(Path(p).is_relative_to(cache) for p in warm["cache_paths"])  # type: ignore[union-attr]
    assert any(cache.rglob("*.nbc"))
    # loading starts only the runtime: the compiler's registries (typed containers...) stay out,
    # and so do the modules of numba's array and list overloads that the kernels' environments
    # name (a compile imports them all; a load needs none of them); neither imports scipy.linalg
    assert cold["typed_containers_loaded"] and not warm["typed_containers_loaded"]
    assert cold["array_overloads_loaded"] == [
        "numba.np.arrayobj", "numba.np.arraymath", "numba.cpython.listobj"]
    assert warm["array_overloads_loaded"] == []
    assert not cold["scipy_linalg_loaded"] and not warm["scipy_linalg_loaded"]
    # nor does LLVM compile anything: numba's runtime (its reference counts) loads from the
    # same directory as the kernels
    assert "nrt" in cold["compiled_libraries"]  # type: ignore[operator]
    assert warm["compiled_libraries"] == []
    assert len(list(cache.rglob("numba_runtime.*.nbo"))) == 1
    # and not one bit of the map changes, against this process's map from the tree's cache too
    assert isinstance(cold["graspable"], int) and cold["graspable"] > 0
    assert cold["digest"] == warm["digest"] == _digest_here()


def test_a_package_that_cannot_hold_the_cache_uses_the_users_cache_dir(tmp_path: Path) -> None:
    # A wheel in a system site-packages: the package's __pycache__ cannot be created. (A chmod
    # would not stop root, which CI may be: a plain file where the directory would go does.)
    site = tmp_path / "site"
    shutil.copytree(REPO / "graspability", site / "graspability",
                    ignore=shutil.ignore_patterns("__pycache__", "grippers"))
    (site / "graspability" / "__pycache__").write_text("not a directory\n")
    user_cache = tmp_path / "xdg-cache"
    env: dict[str, str | None] = {"NUMBA_CACHE_DIR": None, "XDG_CACHE_HOME": str(user_cache)}
    first = _run(_CLUSTERS, pythonpath=site, **env)
    second = _run(_CLUSTERS, pythonpath=site, **env)
    assert Path(str(first["engine_file"])).is_relative_to(site)
    assert first["misses"] and not first["hits"]
    assert second["hits"] and not second["misses"]
    paths = second["cache_paths"]
    assert isinstance(paths, list) and paths
    assert all(Path(p).is_relative_to(user_cache / "numba") for p in paths)
    assert first["labels"] == second["labels"]
    points = np.random.default_rng(7).uniform(0.0, 0.2, (400, 3)).astype(np.float32)
    assert first["labels"] == g.euclidean_clusters(points, 0.012).labels.tolist()


_TEXT_HASH = """
import json, sys
sys.path.insert(0, sys.argv[1])
import text_kernel
value = text_kernel.text_hash("limbero")
print(json.dumps({"same": value == hash("limbero"),
                  "hits": sum(text_kernel.text_hash.stats.cache_hits.values()),
                  "misses": sum(text_kernel.text_hash.stats.cache_misses.values())}))
"""


def test_a_loaded_kernel_finds_the_symbols_numbas_modules_register(tmp_path: Path) -> None:
    # A load imports only what runs; numba's string hash reads the interpreter's hash secret
    # through symbols that numba.cpython.hashing puts into LLVM's table when imported. Had the
    # load left that module out, the loaded kernel would jump to a null address (a segfault).
    (tmp_path / "text_kernel.py").write_text(
        "from graspability._jit import njit\n\n\n@njit(cache=True)\n"
        "def text_hash(text):\n    return hash(text)\n")
    cache = str(tmp_path / "numba-cache")
    runs = []
    for _ in range(2):
        environ = {**os.environ, "NUMBA_CACHE_DIR": cache,
                   "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
        done = subprocess.run([sys.executable, "-c", _TEXT_HASH, str(tmp_path)],
                              capture_output=True, text=True, timeout=900, env=environ,
                              check=False, cwd=REPO)
        assert done.returncode == 0, (done.returncode, done.stderr[-3000:])
        runs.append(json.loads(done.stdout.strip().splitlines()[-1]))
    compiled, loaded = runs
    assert compiled["misses"] and not compiled["hits"]
    assert loaded["hits"] and not loaded["misses"]
    assert compiled["same"] and loaded["same"]  # numba's hash of the text is Python's


def test_a_cache_written_on_another_cpu_is_compiled_again_not_run(tmp_path: Path) -> None:
    # numba keys every entry by the CPU's name and feature string (codegen.magic_tuple());
    # NUMBA_CPU_NAME/NUMBA_CPU_FEATURES make this machine look like another x86-64 model.
    cache = str(tmp_path / "numba-cache")
    here = _run(_CLUSTERS, NUMBA_CACHE_DIR=cache)
    other = _run(_CLUSTERS, NUMBA_CACHE_DIR=cache, NUMBA_CPU_NAME="x86-64",
                 NUMBA_CPU_FEATURES="+64bit,+cmov,+cx8,+fxsr,+mmx,+sse,+sse2")
    other_again = _run(_CLUSTERS, NUMBA_CACHE_DIR=cache, NUMBA_CPU_NAME="x86-64",
                       NUMBA_CPU_FEATURES="+64bit,+cmov,+cx8,+fxsr,+mmx,+sse,+sse2")
    here_again = _run(_CLUSTERS, NUMBA_CACHE_DIR=cache)
    assert here["misses"] and not here["hits"]
    assert other["misses"] and not other["hits"]  # the host's entry was not used
    assert other_again["hits"] and not other_again["misses"]  # its own entry was
    assert here_again["hits"] and not here_again["misses"]  # both entries live side by side
    assert here["labels"] == other["labels"] == here_again["labels"]
    # numba's runtime functions are keyed the same way: compiled once per CPU, then loaded
    for compiled in (here, other):
        assert "nrt" in compiled["compiled_libraries"]  # type: ignore[operator]
    assert other_again["compiled_libraries"] == here_again["compiled_libraries"] == []


_OTHER_MAP = _REPORT + """
import numpy as np
import graspability as g
x = np.arange(0.0, 0.3, 0.004)
gx, gy = np.meshgrid(x, x)
points = np.column_stack([gx.ravel(), gy.ravel(), (0.01 * np.cos(50 * gx + 20 * gy)).ravel()])
scored = g.assess(points, g.load_gripper("scar-e"), g.MatchingSettings(voxel_size_m=0.003))
print(json.dumps({"graspable": scored.counts["graspable"], **kernel_stats()}))
"""


@pytest.mark.slow
def test_after_the_warm_up_a_map_compiles_nothing(tmp_path: Path) -> None:
    cache = tmp_path / "numba-cache"
    environ = {**os.environ, "NUMBA_CACHE_DIR": str(cache),
               "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-m", "graspability._warm_up", "--json"],
                          capture_output=True, text=True, timeout=900, env=environ, cwd=REPO,
                          check=False)
    assert done.returncode == 0, done.stderr[-3000:]
    warmed = json.loads(done.stdout)
    assert warmed["compiled"] > 0 and warmed["loaded"] == 0
    assert all(Path(p).is_relative_to(cache) for p in warmed["cache_dirs"])
    # another field, gripper and voxel size: every kernel it runs comes from the cache
    after = _run(_OTHER_MAP, NUMBA_CACHE_DIR=str(cache))
    assert isinstance(after["graspable"], int) and after["graspable"] > 0
    assert after["hits"] and not after["misses"]

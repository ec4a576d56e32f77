"""The built wheel, installed into a fresh virtualenv, works from any folder.

The wheel is built from this checkout, installed with ``--no-deps`` into a new venv whose
``.pth`` file points at the running interpreter's site-packages (the dependencies are already
there: fast, and no registry needed). Every command runs from an empty temporary folder with no
``PYTHONPATH``, so the checkout's own folders (``configs/``, ``static/``, the packages) cannot be
found by accident: the robot description, the gripper presets and the status page must come
from the wheel's package data. The first ``limbero score`` compiles the kernels for the new
install (numba's cache sits beside the installed sources), hence the generous timeouts.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import sysconfig
import time
from collections.abc import Iterator
from importlib.metadata import version
from pathlib import Path

import httpx
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]

# pytest-timeout's 300 s (pyproject.toml) counts the wheel build in the first test and a whole
# first-run compile of the kernels in the score test: > 300 s beside a busy neighbour (seen at
# load 12 on 2 cpus). The subprocesses keep their own bounds; this one is above their sum.
pytestmark = [pytest.mark.slow, pytest.mark.timeout(1800)]


def _can_build_without_isolation() -> bool:
    """True when this interpreter has the build backend pyproject.toml asks for."""
    try:
        from importlib.metadata import version as dist_version  # noqa: PLC0415

        major = int(dist_version("setuptools").split(".")[0])
    except Exception:  # noqa: BLE001 - absent or unparsable: build in isolation instead
        return False
    return major >= 77


@pytest.fixture(scope="module")
def venv(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A fresh venv with only the wheel of this checkout installed (dependencies by .pth)."""
    root = tmp_path_factory.mktemp("wheel")
    # A copy of the checkout (links kept as links): setuptools builds in the source folder, and
    # a build/ left there from an earlier build would put since-deleted modules in the wheel.
    source = root / "source"
    shutil.copytree(REPO, source, symlinks=True, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "*.egg-info", "__pycache__", "artifacts", "recordings",
        ".*_cache"))
    dist = root / "dist"
    # Without the backend here, pip builds in isolation (and fetches setuptools for it).
    no_isolation = ["--no-build-isolation"] if _can_build_without_isolation() else []
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", *no_isolation,
         "--wheel-dir", str(dist), str(source)],
        check=True, timeout=600, cwd=root, env=_clean_env(),
    )
    (wheel,) = dist.glob("limbero_console-*.whl")
    env_dir = root / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True,
                   timeout=120)
    python = env_dir / "bin" / "python"
    site = Path(subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True, capture_output=True, text=True, timeout=60).stdout.strip())
    (site / "_dependencies.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(python), "install", "--quiet",
         "--no-deps", "--no-index", str(wheel)],
        check=True, timeout=300, env=_clean_env(),
    )
    yield env_dir


def _clean_env() -> dict[str, str]:
    """This process's environment without PYTHONPATH (a worktree puts its checkout there)."""
    return {k: v for k, v in os.environ.items() if k not in {"PYTHONPATH", "PYTHONHOME"}}


def _run(venv: Path, cwd: Path, *args: str,
         timeout: float = 60.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(venv / "bin" / "limbero"), *args], cwd=cwd, env=_clean_env(),
                          capture_output=True, text=True, timeout=timeout, check=False)


def test_the_packages_and_their_data_come_from_the_wheel(venv: Path, tmp_path: Path) -> None:
    code = ("import app.server, graspability, robot._description as d; "
            "print(app.server.__file__); print(graspability.GRIPPER_CONFIG_DIR); "
            "print(d.DEFAULT_DESCRIPTION_PATH); print(app.server.STATIC_DIR)")
    done = subprocess.run([str(venv / "bin" / "python"), "-c", code], cwd=tmp_path,
                          env=_clean_env(), capture_output=True, text=True, timeout=120,
                          check=True)
    paths = [Path(line) for line in done.stdout.splitlines()]
    for path in paths:
        assert venv in path.parents, path  # not the checkout
    package, grippers, description, static = paths
    assert sorted(p.name for p in grippers.iterdir()) == [
        "hubrobo.toml", "limbero.toml", "scar-e.toml"]
    assert description.is_file() and (static / "index.html").is_file()


def test_version(venv: Path, tmp_path: Path) -> None:
    done = _run(venv, tmp_path, "--version")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"limbero {version('limbero-console')}"


def test_score_a_small_scan(venv: Path, tmp_path: Path) -> None:
    x = np.arange(0.0, 0.4, 0.005)
    gx, gy = np.meshgrid(x, x)
    gz = 0.015 * np.sin(40 * gx) * np.cos(35 * gy)  # ridges a gripper can close on
    scan = tmp_path / "ridges.xyz"
    np.savetxt(scan, np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()]), fmt="%.6f")
    done = _run(venv, tmp_path, "score", scan.name, "--voxel", "0.004", "--json",
                "--out", "map.npz", timeout=900)
    assert done.returncode == 0, done.stderr
    payload = json.loads(done.stdout)
    assert payload["points"] == 6400 and payload["gripper"] == "LIMBERO"
    assert payload["candidates"] > 0 and payload["graspable"] > 0
    assert (tmp_path / "map.npz").is_file()


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def test_sim_server_starts_and_serves_its_page(venv: Path, tmp_path: Path) -> None:
    port = _free_port()
    log = (tmp_path / "server.log").open("w")
    process = subprocess.Popen(
        [str(venv / "bin" / "limbero"), "server", "--sim", "--flat-wall", "--port", str(port),
         "--recordings", "rec"], cwd=tmp_path, env=_clean_env(), stdout=log,
        stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 300
        status = None
        while time.monotonic() < deadline and process.poll() is None:
            try:
                status = httpx.get(f"http://127.0.0.1:{port}/api/status", timeout=2)
                break
            except httpx.TransportError:
                time.sleep(0.2)
        assert status is not None, (tmp_path / "server.log").read_text()[-3000:]
        assert status.status_code == 200 and status.json()["mode"] == "sim"
        page = httpx.get(f"http://127.0.0.1:{port}/", timeout=5)
        assert page.status_code == 200 and "STOP" in page.text  # the status page, package data
    finally:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=10)
        log.close()

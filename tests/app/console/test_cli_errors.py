"""Bad input to the console commands: a clear one-line error and exit status 2, no traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "app.cli", *args], cwd=cwd, text=True,
                          capture_output=True, timeout=60, check=False)


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (("inspect", "missing.pcd"), "missing.pcd"),
        (("inspect", "--voxel", "0.5"), "voxel size must be"),
        (("play", "missing.mcap"), "missing.mcap"),
        (("play", "not_a_session.mcap"), "not_a_session.mcap: "),  # names the file, says why
        (("console", "--robot", "http://127.0.0.1:8000/ws"), "must start with ws://"),
    ],
)
def test_bad_input_is_refused_in_words(tmp_path: Path, args: tuple[str, ...],
                                       expected: str) -> None:
    (tmp_path / "not_a_session.mcap").write_bytes(b"hello")
    result = _run(*args, cwd=tmp_path)
    assert result.returncode == 2, result.stdout + result.stderr
    assert expected in result.stderr  # errors go to stderr, stdout stays for the URL
    assert result.stdout == ""
    assert "Traceback" not in result.stdout + result.stderr

"""The conventions every ``limbero`` command keeps: --version, --log-level, plain help."""

from __future__ import annotations

import subprocess
import sys
from importlib.metadata import version

import pytest

from app.cli import COMMANDS

LIMBERO = [sys.executable, "-m", "app.cli"]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*LIMBERO, *args], capture_output=True, text=True, timeout=60,
                          check=False)


def test_version() -> None:
    done = _run("--version")
    assert done.returncode == 0
    assert done.stdout.strip() == f"limbero {version('limbero-console')}"


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_command_takes_log_level_and_has_plain_help(command: str) -> None:
    done = _run(command, "--help")
    assert done.returncode == 0, done.stderr
    assert "--log-level {debug,info,warning,error}" in done.stdout
    for markup in ("``", ":func:", ":class:", ":mod:"):  # reST is for the docs, not a terminal
        assert markup not in done.stdout


def test_the_overview_is_plain_text() -> None:
    done = _run("--help")
    assert done.returncode == 0
    assert "``" not in done.stdout
    assert all(name in done.stdout for name in COMMANDS)


def test_port_means_the_http_port_everywhere() -> None:
    for command in ("demo", "console", "inspect", "play", "server"):
        help_text = _run(command, "--help").stdout
        assert "--port" in help_text and "HTTP port" in " ".join(help_text.split()), command


def test_a_log_level_after_a_terrain_action_is_taken(tmp_path) -> None:
    done = _run("terrain", "synth", "--out", str(tmp_path / "x.txt"), "--log-level", "debug")
    assert done.returncode == 2  # the bad suffix, not an unknown --log-level
    assert "--out must end in .pcd" in done.stderr

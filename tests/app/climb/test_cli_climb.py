"""``limbero climb`` through the real entry point: exit codes, the JSON report, real climbs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from app.climb import REPORT_KEYS

LIMBERO = Path(sys.executable).with_name("limbero")


def _climb(*args: str | Path, timeout: float = 900) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(LIMBERO), "climb", *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, check=False)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--fast", "--up", "-1"], "--up must be within"),
        (["--fast", "--up", "nan"], "--up must be within"),
        (["--fast", "--up", "11"], "--up must be within"),
        (["--fast", "--max-steps", "0"], "--max-steps must be within"),
        (["--fast", "--seed", "-2"], "--seed must be a non-negative integer"),
        (["--fast", "--incline", "0"], "--incline must be within"),
        (["--fast", "--terrain", "/no/such/wall.pcd"], "no such file"),
        (["--fast", "--start", "1,2,3"], None),
        (["--up", "0.1"], None),  # neither --fast nor --sim: usage error
        (["--fast", "--sim"], None),
        (["--fast", "--seed", "1", "--terrain", "x.pcd"], None),
    ],
)
def test_bad_arguments_exit_2_without_climbing(args: list[str], needle: str | None) -> None:
    done = _climb(*args, timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stdout == ""
    if needle is not None:
        lines = done.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("limbero climb: ") and needle in lines[0]


def test_a_short_fast_climb_climbs_and_reports_every_key() -> None:
    done = _climb("--fast", "--up", "0.04", "--json")
    assert done.returncode == 0, done.stderr + done.stdout
    report = json.loads(done.stdout)
    assert list(report) == list(REPORT_KEYS)
    assert report["reached"] is True and report["stopped_because"] == "goal reached"
    assert report["climbed_m"] > 0.025  # the world's truth, not the estimate
    assert report["steps"] >= 2 and report["base_moves"] >= 1
    assert report["falls"] == report["faults"] == report["slips"] == report["refusals"] == 0
    assert report["operator_actions"] == 1
    assert report["min_stability_margin_m"] >= 0.02
    assert report["min_torque_margin_nm"] > 0
    assert report["sim_seconds"] > 5.0
    assert done.stderr == ""  # --json: the object only


def test_a_climb_cut_short_exits_1_and_says_why() -> None:
    done = _climb("--fast", "--up", "0.04", "--max-steps", "1")
    assert done.returncode == 1, done.stderr
    report = json.loads(done.stdout)
    assert report["reached"] is False
    assert report["steps"] + report["base_moves"] == 1
    assert report["stopped_because"] == "step or time limit reached"
    assert "step or time limit reached" in done.stderr  # the human line without --json


@pytest.mark.slow
@pytest.mark.e2e  # opt-in: minutes of real time, and it falls where the --fast climb falls
def test_a_short_sim_climb_on_the_real_time_stack() -> None:
    done = _climb("--sim", "--up", "0.03", "--json", timeout=900)
    assert done.returncode == 0, done.stderr + done.stdout
    report = json.loads(done.stdout)
    assert list(report) == list(REPORT_KEYS)
    assert report["reached"] is True and report["climbed_m"] > 0.015
    assert report["falls"] == 0 and report["faults"] == 0

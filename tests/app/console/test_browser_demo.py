"""``limbero demo``: one URL and the token printed; the scored synthetic field and the robot on
screen in headless Chromium; Ctrl+C stops the server it started."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def test_demo_prints_one_url_and_shows_the_scored_field(
    run_cli: Any, open_page: Any, port: int, artifacts: Path, tmp_path: Path
) -> None:
    cli = run_cli("demo", "--port", str(port))
    match = cli.wait_for(r"open (http://127\.0\.0\.1:\d+/login/\S+)  \(control token (\S+);", 180)
    url, token = match.group(1), match.group(2)
    assert len(token) >= 8
    page = open_page(url)
    page.wait_text("You control the robot", 60)
    page.tab("Map")
    page.wait_text("candidates", 120)
    page.wait_text("🟢 verified", 120)  # the status strip: grips pull-tested at the start
    page.settle(2.0)
    page.screenshot(artifacts / "demo.png")
    assert cli.stop() == 0
    output = "\n".join(cli.lines)
    assert len(re.findall(r"https?://", output)) == 1, output  # viser's banner is swallowed
    assert "Traceback" not in output, output
    assert list((tmp_path / "recordings").glob("*.mcap")), "the demo recorded no session"

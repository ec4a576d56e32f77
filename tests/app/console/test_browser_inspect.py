"""``limbero inspect`` in headless Chromium: the synthetic field scored, clicked, rescored."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import pytest

pytestmark = [pytest.mark.browser, pytest.mark.slow]


def test_inspect_scores_the_synthetic_field_and_reads_a_click(
    run_cli: Any, open_page: Any, port: int, artifacts: Path, tmp_path: Path
) -> None:
    cli = run_cli("inspect", "--port", str(port))
    url = cli.wait_for(r"inspect: (http://127\.0\.0\.1:\d+)", 60).group(1)
    page = open_page(url)
    page.wait_text("scored with limbero", 90)
    page.wait_text("candidates", 10)
    page.settle()
    page.screenshot(artifacts / "inspect.png")
    page.click_canvas(0.5, 0.5)
    page.wait_text("% (", 15)
    text = page.text()
    assert "score" in text and "nearest candidate" in text
    # Rescoring with a lower threshold in the worker thread: the status line comes back.
    page.fill_number("Graspable ≥ (%)", "60")
    page.wait_text("scored with limbero", 90)
    page.click_button("Export .npz")
    page.wait_text("wrote", 20)
    assert list(tmp_path.glob("*.npz")), "the export wrote no file"
    page.screenshot(artifacts / "inspect_clicked.png")
    time.sleep(0.2)

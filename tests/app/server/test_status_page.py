"""The status page in a real headless Chromium: status, faults and a stop button that works."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

RunningServer = Any  # conftest.RunningServer

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-gpu",
                 "--disable-background-networking"]


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    if not Path(CHROMIUM).exists():
        pytest.skip(f"{CHROMIUM} not installed")
    from playwright.sync_api import sync_playwright  # noqa: PLC0415 - only browser tests

    with sync_playwright() as pw:
        chromium = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS,
                                      headless=True)
        yield chromium
        chromium.close()


@pytest.mark.browser
def test_stop_button_with_token_from_the_fragment(shared_server: RunningServer,
                                                  browser: Any) -> None:
    page = browser.new_page()
    try:
        page.goto(f"{shared_server.http_url}/#token={shared_server.token}")
        page.wait_for_function("document.getElementById('link').textContent.includes('observer')",
                               timeout=10_000)
        page.wait_for_function("document.getElementById('robot').textContent.includes('running')",
                               timeout=10_000)
        page.wait_for_function("document.querySelectorAll('#limbs tr.limb').length === 4",
                               timeout=10_000)
        assert shared_server.hub.lease.holder is None  # watching with the token takes no lease
        stops = shared_server.hub.submitted["stop"]
        page.click("#stop")
        page.wait_for_function(
            "document.getElementById('stop-result').textContent.startsWith('Stopped')",
            timeout=10_000)
        assert shared_server.hub.submitted["stop"] == stops + 1
        href = page.get_attribute("#console-link", "href")
        assert href == shared_server.settings.console_url
    finally:
        page.close()


@pytest.mark.browser
def test_stop_button_asks_for_the_token(shared_server: RunningServer, browser: Any) -> None:
    page = browser.new_page()
    answers = ["wrong-token", shared_server.token]
    try:
        page.on("dialog", lambda dialog: dialog.accept(answers.pop(0)))
        page.goto(shared_server.http_url + "/")
        page.wait_for_function("document.getElementById('link').textContent.includes('observer')",
                               timeout=10_000)
        stops = shared_server.hub.submitted["stop"]
        page.click("#stop")  # wrong token: the hello is refused, nothing is stopped
        page.wait_for_function("document.getElementById('link').textContent.includes('refused')",
                               timeout=10_000)
        assert shared_server.hub.submitted["stop"] == stops
        page.wait_for_function("document.getElementById('link').textContent.includes('observer')",
                               timeout=10_000)
        page.click("#stop")
        page.wait_for_function(
            "document.getElementById('stop-result').textContent.startsWith('Stopped')",
            timeout=10_000)
        assert shared_server.hub.submitted["stop"] == stops + 1
    finally:
        page.close()

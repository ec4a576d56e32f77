"""Fixtures for the console: CLI processes on free ports and a headless Chromium."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from app.console._demo import SimServer, free_port

REPO = Path(__file__).resolve().parents[3]
ARTIFACTS = REPO / "artifacts"
CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-gpu",
    "--disable-background-networking", "--disable-component-update", "--no-first-run",
]


class CliProcess:
    """A ``limbero`` sub-command in a child process; its output is collected in a thread."""

    def __init__(self, *args: str, cwd: Path) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "app.cli", *args], cwd=cwd, env=env,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, pattern: str, timeout_s: float) -> re.Match[str]:
        """The first output line matching ``pattern``; fails with the output if none comes."""
        deadline = time.monotonic() + timeout_s
        rx = re.compile(pattern)
        while time.monotonic() < deadline:
            for line in list(self.lines):
                if (m := rx.search(line)) is not None:
                    return m
            if self.proc.poll() is not None:
                break
            time.sleep(0.1)
        pytest.fail(f"no line matching {pattern!r}; output:\n" + "\n".join(self.lines[-60:]))

    def stop(self) -> int:
        """Ctrl+C the child (its cleanup runs) and wait; kill it if it hangs."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        return int(self.proc.returncode)


@pytest.fixture
def run_cli(tmp_path: Path) -> Iterator[type[CliProcess]]:
    """Start ``limbero`` sub-commands in ``tmp_path``; all are stopped at teardown."""
    started: list[CliProcess] = []

    class _Started(CliProcess):
        def __init__(self, *args: str) -> None:
            super().__init__(*args, cwd=tmp_path)
            started.append(self)

    yield _Started  # type: ignore[misc]
    for process in started:
        process.stop()


@pytest.fixture(scope="module")
def chromium() -> Iterator[object]:
    """A headless Debian Chromium driven by playwright.

    Module-scoped: playwright's sync API runs an event loop on the main thread while it is open,
    and a session-long one breaks every later test that calls ``asyncio.run`` (or opens its own
    playwright)."""
    if not Path(CHROMIUM).exists():
        pytest.skip(f"{CHROMIUM} not installed")
    from playwright.sync_api import sync_playwright  # noqa: PLC0415 (browser tests only)

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS,
                                     headless=True)
        yield browser
        browser.close()


@pytest.fixture
def artifacts() -> Path:
    """Where screenshots go (gitignored)."""
    ARTIFACTS.mkdir(exist_ok=True)
    return ARTIFACTS


class ConsolePage:
    """One browser tab on a console, with the few gestures the tests need."""

    def __init__(self, browser: Any, url: str, *, width: int = 1400, height: int = 900):
        self.width, self.height = width, height
        self.page = browser.new_page(viewport={"width": width, "height": height})
        self.page.goto(url)
        self.page.wait_for_selector("canvas", timeout=30_000)

    def text(self) -> str:
        """Everything rendered as text (hidden tabs excluded)."""
        return str(self.page.inner_text("body"))

    def wait_text(self, text: str, timeout_s: float) -> float:
        """Wait until ``text`` is on screen; returns the seconds it took."""
        t0 = time.monotonic()
        try:
            self.page.wait_for_function("t => document.body.innerText.includes(t)", arg=text,
                                        timeout=timeout_s * 1000, polling=50)
        except Exception:
            pytest.fail(f"{text!r} not on screen after {timeout_s} s; screen:\n{self.text()}")
        return time.monotonic() - t0

    def click_canvas(self, fx: float, fy: float) -> None:
        """Click the 3D view at a fraction of the window (viser turns it into a ray)."""
        self.page.mouse.click(fx * self.width, fy * self.height)

    def click_button(self, name: str) -> None:
        """Click the first visible button whose label contains ``name``."""
        self.page.get_by_role("button", name=name).locator("visible=true").first.click()

    def tab(self, name: str) -> None:
        """Open a tab of the control panel."""
        self.page.get_by_role("tab", name=name).first.click()

    def fill_number(self, label: str, value: str) -> None:
        """Type into the number box of the row labelled ``label`` and press Enter."""
        label_el = self.page.locator(f"label:has-text('{label}')").first
        box = label_el.locator("xpath=ancestor::*[.//input][1]").locator("input").last
        box.fill(value)
        box.press("Enter")

    def settle(self, seconds: float = 2.0) -> None:
        """Let software WebGL draw before a screenshot."""
        time.sleep(seconds)

    def screenshot(self, path: Path) -> None:
        """Save a PNG artefact."""
        self.page.screenshot(path=str(path))


@pytest.fixture
def open_page(chromium: Any) -> Iterator[Any]:
    """``open_page(url) -> ConsolePage``; the tabs are closed at teardown."""
    pages: list[ConsolePage] = []

    def _open(url: str) -> ConsolePage:
        page = ConsolePage(chromium, url)
        pages.append(page)
        return page

    yield _open
    for page in pages:
        page.page.close()


@pytest.fixture
def port() -> int:
    """A free port for a console."""
    return free_port()


def project_to_screen(camera: Any, point_world: Any) -> tuple[float, float]:
    """Where a world point appears in the browser, as window fractions (x right, y down).

    viser's camera pose is OpenCV-style (x right, y down, z forward), ``fov`` vertical [rad].
    """
    import numpy as np  # noqa: PLC0415
    import viser.transforms as vtf  # noqa: PLC0415

    rot = vtf.SO3(np.asarray(camera.wxyz)).as_matrix()
    p_cam = rot.T @ (np.asarray(point_world, dtype=float) - np.asarray(camera.position))
    if p_cam[2] <= 0:
        raise AssertionError(f"point {point_world} is behind the camera")
    half_h = np.tan(camera.fov / 2.0)
    half_w = half_h * camera.aspect
    return (0.5 + 0.5 * p_cam[0] / p_cam[2] / half_w, 0.5 + 0.5 * p_cam[1] / p_cam[2] / half_h)


@pytest.fixture
def screen_of() -> Any:
    """``screen_of(camera, point) -> (fx, fy)``: :func:`project_to_screen` for tests."""
    return project_to_screen


@pytest.fixture
def another_port() -> Any:
    """A function returning further free ports."""
    return free_port


@pytest.fixture
def start_sim(tmp_path: Path) -> Iterator[Any]:
    """``start_sim(**env) -> SimServer``: the real server on the emulated chain (the scored
    synthetic field unless ``LIMBERO_FLAT_WALL="true"``), recording under ``tmp_path``; stopped
    at teardown.

    The heartbeat timeout is 1.5 s instead of 0.5 s: this 2-core machine runs software WebGL
    and other test suites at once, and starves the server's loop for more than 0.5 s.
    """
    servers: list[SimServer] = []

    def _start(**env: str) -> SimServer:
        server = SimServer(recordings_dir=tmp_path / "recordings",
                           extra_env={"LIMBERO_HEARTBEAT_TIMEOUT_S": "1.5", **env})
        server.start(timeout_s=300)  # a 2-core machine shared by many test runs: 100 s seen
        servers.append(server)
        return server

    yield _start
    for server in servers:
        server.stop()


def wait_until(condition: Any, timeout_s: float, what: str, context: Any = None) -> None:
    """Poll ``condition()`` until true; fail naming ``what`` (and ``context``) on timeout."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.05)
    pytest.fail(f"timed out waiting for {what}; {context}")


def grip_of(console: Any, limb: str) -> str | None:
    """``limb``'s grip state in the console's latest telemetry (None before any)."""
    telemetry = console.app.latest
    if telemetry is None:
        return None
    return next((t.grip for t in telemetry.limbs if t.limb == limb), None)




def console_with_acks(sim: SimServer, port: int) -> tuple[Any, list[tuple[str | None, bool, str]]]:
    """A controlling console on ``sim`` and the list its acknowledgements land in, as
    ``(command kind, accepted, message)``; the caller closes the console."""
    from app.console._cli_console import ConsoleSession  # noqa: PLC0415

    console = ConsoleSession(sim.ws_url, sim.token, port)
    acks: list[tuple[str | None, bool, str]] = []
    console.link.listeners.ack.append(lambda a, kind: acks.append((kind, a.accepted, a.message)))
    return console, acks


@pytest.fixture
def helpers() -> Any:
    """``(wait_until, grip_of, console_with_acks)`` for the browser tests."""
    return wait_until, grip_of, console_with_acks

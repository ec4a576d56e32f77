"""Console benchmark: ``limbero demo`` start → scored terrain on screen, and click → preview.

Runs the real ``limbero demo`` (simulated server child + console) on free ports and drives it
with headless Debian Chromium. Prints figures; goals: < 10 s to the map, < 100 ms per preview.

    .venv/bin/python bench/console.py [--clicks 10]
"""

from __future__ import annotations

import argparse
import re
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time

from playwright.sync_api import sync_playwright

CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-gpu",
    "--disable-background-networking", "--disable-component-update", "--no-first-run",
]


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _wait_line(lines: list[str], pattern: str, timeout_s: float) -> re.Match[str]:
    rx = re.compile(pattern)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for line in list(lines):
            if (m := rx.search(line)) is not None:
                return m
        time.sleep(0.02)
    raise SystemExit("no line matching %r; output:\n%s" % (pattern, "\n".join(lines[-40:])))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clicks", type=int, default=10)
    args = parser.parse_args()
    port = _free_port()
    workdir = tempfile.mkdtemp(prefix="bench-console-")
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "demo", "--port", str(port)],
                            cwd=workdir, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    lines: list[str] = []

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line.rstrip("\n"))

    threading.Thread(target=read, daemon=True).start()
    try:
        url = _wait_line(lines, r"open (http://127\.0\.0\.1:\d+)", 120).group(1)
        t_url = time.monotonic() - t0
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path="/usr/bin/chromium",
                                         args=CHROMIUM_ARGS, headless=True)
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.goto(url)
            page.get_by_role("tab", name="Map").first.click(timeout=60_000)
            page.wait_for_function("() => document.body.innerText.includes('candidates')",
                                   timeout=120_000, polling=20)
            t_map = time.monotonic() - t0
            page.wait_for_function(
                "() => document.body.innerText.includes('You control the robot')",
                timeout=30_000, polling=20)
            page.get_by_role("tab", name="Step").first.click()
            times_ms: list[float] = []
            previous = ""
            for k in range(args.clicks):
                fx, fy = 0.35 + 0.01 * k, 0.5 + 0.005 * k
                t_click = time.monotonic()
                page.mouse.click(fx * 1400, fy * 900)
                handle = page.wait_for_function(
                    """prev => { const t = document.body.innerText;
                                 const i = t.indexOf('Foothold for');
                                 if (i < 0) return false;
                                 const s = t.slice(i, i + 80);
                                 return s !== prev ? s : false; }""",
                    arg=previous, timeout=10_000, polling="raf")
                times_ms.append((time.monotonic() - t_click) * 1000.0)
                previous = str(handle.json_value())
                time.sleep(0.3)
            browser.close()
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
    print(f"demo start -> URL printed:            {t_url:6.2f} s")
    print(f"demo start -> scored terrain on screen: {t_map:6.2f} s   (goal < 10 s)")
    median = statistics.median(times_ms)
    print(f"click -> preview on screen ({len(times_ms)} clicks): median {median:.0f} ms, "
          f"min {min(times_ms):.0f} ms, max {max(times_ms):.0f} ms   (goal < 100 ms)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

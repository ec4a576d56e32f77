"""Console benchmark: ``limbero demo`` start → scored terrain on screen, and click → preview.

Runs the real ``limbero demo`` (simulated server child + console) on free ports and drives it
with headless Debian Chromium. Prints figures; goals: < 10 s to the map, < 100 ms per preview.
The click is timed in the page, as the operator sees it: from the pointer going down to the
animation frame after the preview's text entered the DOM. The same click timed from this
process (playwright's click and a poll every animation frame) adds the CDP round trips.

With ``--gait`` it then runs the browser test that drives a whole gait cycle through the UI
(four steps and a base move, no tab switch: tests/app/console/test_browser_gait.py) and
prints its operator actions and time per step beside the paper's 3.8 minutes per step: the
manual teleop path.

With ``--planner`` it drives the planner panel instead (the supervised path): the real server
on the emulated chain and a console in this process, headless Chromium on the page; the
operator types the goal, presses *Plan climb* and *Climb*, and presses *Resume* only when the
climb pauses for a host stall (a bus that fell behind: the pause says so). Every click and
every number typed counts as an operator action. It prints the actions, the steps done (swing
and base), the seconds per swing step beside the paper's 3.8 minutes, and every pause's reason.

    .venv/bin/python bench/console.py [--clicks 10] [--gait | --gait-only]
    .venv/bin/python bench/console.py --planner [--up-cm 10] [--minutes 20]
"""

from __future__ import annotations

import argparse
import os
import random
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time

from playwright.sync_api import sync_playwright

from app.console._demo import free_port

PAPER_MINUTES_PER_STEP = 3.8
"""LIMBERO paper: mean time per step of its teleoperated climb."""
GAIT_TEST = "tests/app/console/test_browser_gait.py"

CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-gpu",
    "--disable-background-networking", "--disable-component-update", "--no-first-run",
]


# The preview block's first 80 characters once they differ from the last preview's.
_PREVIEW_CHANGED = """prev => { const t = document.body.innerText;
    let i = t.indexOf('Foothold for');
    if (i < 0) i = t.indexOf('PREVIEW REFUSED');
    if (i < 0) return false;
    const s = t.slice(i, i + 80);
    return s !== prev ? s : false; }"""


# In the page: when the pointer went down, when a new preview text entered the DOM, and the
# first animation frame after it (the frame that paints it), on the page's clock [ms].
_CLICK_TIMER = """
window.__clicks = [];
addEventListener('pointerdown', () => window.__clicks.push({down: performance.now()}), true);
let lastPreview = '';
new MutationObserver(() => {
  const c = window.__clicks[window.__clicks.length - 1];
  if (!c || c.text) return;
  const t = document.body.innerText;
  let i = t.indexOf('Foothold for');
  if (i < 0) i = t.indexOf('PREVIEW REFUSED');
  if (i < 0) return;
  const s = t.slice(i, i + 80);
  if (s === lastPreview) return;
  lastPreview = s;
  c.text = performance.now();
  requestAnimationFrame(() => { c.painted = performance.now(); });
}).observe(document, {subtree: true, childList: true, characterData: true});
"""


def _wait_line(lines: list[str], pattern: str, timeout_s: float) -> re.Match[str]:
    rx = re.compile(pattern)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for line in list(lines):
            if (m := rx.search(line)) is not None:
                return m
        time.sleep(0.02)
    raise SystemExit("no line matching %r; output:\n%s" % (pattern, "\n".join(lines[-40:])))


def _pick_cost_ms() -> tuple[int, float]:
    """The console's own work per click on the demo's map: pick along the ray + normal."""
    import numpy as np  # noqa: PLC0415

    import graspability  # noqa: PLC0415
    from app.console._picking import pick_point_along_ray  # noqa: PLC0415
    from app.console._terrain_map import surface_normal_at  # noqa: PLC0415

    pts = graspability.synthetic_test_field()
    centre = pts.mean(axis=0)
    samples = []
    for k in range(20):
        origin = centre + np.array([0.01 * k, -0.8, 0.6])
        t = time.perf_counter()
        i = pick_point_along_ray(pts, origin, centre - origin, radius_m=0.004)
        if i is not None:
            surface_normal_at(pts, pts[i], radius_m=0.02, toward=(0, -0.87, 0.5))
        samples.append((time.perf_counter() - t) * 1000.0)
    return len(pts), statistics.median(samples)


def gait_figures() -> int:
    """Run the gait-cycle browser test; print its actions and time per step by the paper's."""
    repo = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    t0 = time.monotonic()
    run = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-s", "-p", "no:cacheprovider", "-m", "gait",
         GAIT_TEST],  # the gait test is opt-in (pytest -m gait): the default run deselects it
        cwd=repo, capture_output=True, text=True, check=False,
    )
    lines = [line for line in run.stdout.splitlines() if line.startswith("gait:")]
    if run.returncode != 0 or not lines:
        print(run.stdout[-4000:])
        print(f"gait cycle failed (exit {run.returncode})")
        return 1
    print(f"gait cycle through the UI (four steps and a base move, no tab switch; "
          f"{time.monotonic() - t0:.0f} s with the server start):")
    steps = []
    for line in lines:
        print("  " + line[len("gait: "):])
        m = re.match(r"gait: step \S+: (\d+) operator actions, ([\d.]+) s", line)
        if m:
            steps.append((int(m.group(1)), float(m.group(2))))
    if steps:
        actions = statistics.mean(a for a, _ in steps)
        seconds = statistics.mean(t for _, t in steps)
        print(f"manual teleop path, per step: {actions:.2f} operator actions, {seconds:.1f} s = "
              f"{seconds / 60.0:.2f} min "
              f"(paper: {PAPER_MINUTES_PER_STEP} min per step; simulated robot, this host)")
    return 0


def planner_figures(up_cm: float, minutes: float) -> int:
    """Climb ``up_cm`` through the planner panel; print actions and time per step."""
    from app.console._cli_console import ConsoleSession  # noqa: PLC0415
    from app.console._demo import SimServer  # noqa: PLC0415

    t0 = time.monotonic()
    sim = SimServer(recordings_dir=None, extra_env={"LIMBERO_HEARTBEAT_TIMEOUT_S": "1.5"})
    sim.start(timeout_s=300)
    console = ConsoleSession(sim.ws_url, sim.token, free_port())
    actions: list[str] = []
    pauses: list[str] = []
    steps: list[tuple[str, float]] = []  # (kind, wall s when done)
    try:
        app = console.app

        def latest_climb() -> object:
            t = app.latest
            return None if t is None else t.climb

        deadline = time.monotonic() + 600
        while time.monotonic() < deadline:
            t = app.latest
            if t is not None and app.terrain.terrain is not None and len(t.limbs) == 4 \
                    and all(limb.grip == "verified" for limb in t.limbs):
                break
            time.sleep(0.2)
        else:
            raise SystemExit("the start-up grips were never all verified")
        t_ready = time.monotonic() - t0
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path="/usr/bin/chromium",
                                         args=CHROMIUM_ARGS, headless=True)
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.goto(console.url)
            page.wait_for_function(
                "() => document.body.innerText.includes('You control the robot')",
                timeout=120_000, polling=100)

            def click(name: str, *, exact: bool = False) -> None:
                actions.append(f"click {name}")
                page.get_by_role("button", name=name, exact=exact).locator(
                    "visible=true").first.click(timeout=60_000)

            actions.append("type the goal")
            label = page.locator("label:has-text('Climb up (cm)')").first
            box = label.locator("xpath=ancestor::*[.//input][1]").locator("input").last
            box.fill(f"{up_cm:g}")
            box.press("Enter")
            click("Plan climb")
            page.wait_for_function("() => /Plan: |NO PLAN/.test(document.body.innerText)",
                                   timeout=300_000, polling=200)
            plan = app.planner.plan
            if plan is None or not plan.steps:
                raise SystemExit(f"no plan: {plan.stopped_because if plan else 'none came'}")
            t_start = time.monotonic()
            click("Climb", exact=True)
            end = t_start + minutes * 60.0
            done_seen, kind_now = 0, "?"
            phase = "idle"
            while time.monotonic() < end:
                climb = latest_climb()
                if climb is None:
                    time.sleep(0.2)
                    continue
                phase = climb.phase  # type: ignore[attr-defined]
                current = climb.current  # type: ignore[attr-defined]
                if current is not None:
                    kind_now = current.kind
                while climb.steps_done > done_seen:  # type: ignore[attr-defined]
                    done_seen += 1
                    steps.append((kind_now, time.monotonic() - t_start))
                if phase in {"done", "aborted"}:
                    break
                if phase == "paused":
                    reason = climb.pause_reason  # type: ignore[attr-defined]
                    pauses.append(reason)
                    if "bus" not in reason and "servo readings" not in reason:
                        break  # a pause the operator would have to think about: stop here
                    time.sleep(2.5)  # the chain answers again
                    click("Resume")
                    time.sleep(1.0)
                time.sleep(0.2)
            wall = time.monotonic() - t_start
            climb = latest_climb()
            climbed = 0.0 if climb is None else climb.climbed_m  # type: ignore[attr-defined]
            if phase not in {"done", "aborted"}:
                click("Abort")
            browser.close()
    finally:
        console.close()
        sim.stop()
    swings = [t for kind, t in steps if kind == "swing"]
    print(f"planner panel path (server start to four verified grips: {t_ready:.0f} s):")
    print(f"  goal {up_cm:g} cm up; ended '{phase}' after {wall:.0f} s, climbed "
          f"{climbed * 100:.1f} cm; {len(steps)} plan steps done ({len(swings)} swing, "
          f"{len(steps) - len(swings)} base)")
    print(f"  operator actions: {len(actions)} ({'; '.join(actions)})")
    for reason in dict.fromkeys(pauses):
        print(f"  paused: {reason} (x{pauses.count(reason)})")
    if swings:
        per_step = wall / len(swings) if phase == "done" else swings[-1] / len(swings)
        print(f"planner panel path, per swing step: {len(actions) / len(swings):.2f} operator "
              f"actions, {per_step:.1f} s = {per_step / 60.0:.2f} min "
              f"(paper: {PAPER_MINUTES_PER_STEP} min per step; simulated robot, this host)")
    else:
        print("per swing step: no swing step finished")
    return 0 if swings else 1


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clicks", type=int, default=10)
    parser.add_argument("--gait", action="store_true",
                        help="then drive a gait cycle through the UI and print its figures")
    parser.add_argument("--gait-only", action="store_true",
                        help="only the gait cycle")
    parser.add_argument("--planner", action="store_true",
                        help="only the planner panel path: plan and climb, supervised")
    parser.add_argument("--up-cm", type=float, default=10.0,
                        help="the planner path's goal [cm up the slope] (default 10)")
    parser.add_argument("--minutes", type=float, default=20.0,
                        help="the planner path's time limit (default 20)")
    parser.add_argument("--cold", action="store_true",
                        help="start the demo with an empty field cache (a first run on a new "
                             "machine builds the synthetic field: ~1.7 s more)")
    args = parser.parse_args()
    if args.gait_only:
        return gait_figures()
    if args.planner:
        return planner_figures(args.up_cm, args.minutes)
    n_pick, pick_ms = _pick_cost_ms()  # builds the field, so a warm cache unless --cold
    port = free_port()
    workdir = tempfile.mkdtemp(prefix="bench-console-")
    env = dict(os.environ)
    if args.cold:
        env["LIMBERO_CACHE_DIR"] = tempfile.mkdtemp(prefix="bench-console-cache-")
    print(f"field cache: {'cold (empty)' if args.cold else 'warm'}")
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "demo", "--port", str(port)],
                            cwd=workdir, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=env)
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
            page.add_init_script(_CLICK_TIMER)
            page.goto(url)
            page.wait_for_selector("canvas", timeout=60_000)
            t_canvas = time.monotonic() - t0
            page.get_by_role("tab", name="Map").first.click(timeout=60_000)
            t_panel = time.monotonic() - t0
            page.wait_for_function("() => document.body.innerText.includes('candidates')",
                                   timeout=120_000, polling=20)
            t_map = time.monotonic() - t0
            page.wait_for_function(
                "() => document.body.innerText.includes('You control the robot')",
                timeout=30_000, polling=20)
            page.get_by_role("tab", name="Step").first.click()
            # A foothold is previewed for a released swing limb: select limb_0, release it.
            page.get_by_role("button", name="0 front-left").first.click()
            page.get_by_role("button", name="Release").first.click()
            page.get_by_role("tab", name="Limbs").first.click()
            page.wait_for_function(
                "() => /0 front-left \\(swing\\)\\s+open/.test(document.body.innerText)",
                timeout=90_000, polling=100)
            page.get_by_role("tab", name="Step").first.click()
            times_ms: list[float] = []
            in_page_ms: list[tuple[float, float]] = []  # (pointer down -> text, -> painted)
            previous = ""
            refused = 0
            misses = 0
            rng = random.Random(0)
            while len(times_ms) < args.clicks and misses < 4 * args.clicks:
                # Somewhere on the map (left of the panel); gaps between rocks are misses.
                fx, fy = rng.uniform(0.25, 0.65), rng.uniform(0.3, 0.75)
                t_click = time.monotonic()
                page.mouse.click(fx * 1400, fy * 900)
                try:
                    handle = page.wait_for_function(_PREVIEW_CHANGED, arg=previous,
                                                    timeout=4_000, polling="raf")
                except Exception:
                    misses += 1
                    continue
                times_ms.append((time.monotonic() - t_click) * 1000.0)
                page.wait_for_function("() => window.__clicks.at(-1).painted", timeout=4_000)
                c = page.evaluate("window.__clicks.at(-1)")
                in_page_ms.append((c["text"] - c["down"], c["painted"] - c["down"]))
                previous = str(handle.json_value())
                refused += previous.startswith("PREVIEW REFUSED")
                time.sleep(0.3)
            if not times_ms:
                page.screenshot(path=f"{workdir}/failed_click.png")
                raise SystemExit(f"no click gave a preview; see {workdir}/failed_click.png")
            browser.close()
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
    print(f"console share of a click (ray pick + surface normal on {n_pick:,} points): "
          f"median {pick_ms:.1f} ms")
    print(f"demo start -> URL printed:            {t_url:6.2f} s")
    print(f"demo start -> page loaded (canvas):   {t_canvas:6.2f} s; panel {t_panel:.2f} s")
    print(f"demo start -> scored terrain on screen: {t_map:6.2f} s   (goal < 10 s)")
    painted = [b for _, b in in_page_ms]
    print(f"click -> preview painted, in the page ({len(painted)} clicks): median "
          f"{statistics.median(painted):.0f} ms, min {min(painted):.0f} ms, max "
          f"{max(painted):.0f} ms   (goal < 100 ms); text in the DOM at median "
          f"{statistics.median(a for a, _ in in_page_ms):.0f} ms")
    median = statistics.median(times_ms)
    print(f"click -> preview seen from the benchmark (playwright click + rAF poll): median "
          f"{median:.0f} ms, min {min(times_ms):.0f} ms, max {max(times_ms):.0f} ms; "
          f"{refused} answered with a refusal, {misses} clicks missed the map")
    return gait_figures() if args.gait else 0


if __name__ == "__main__":
    raise SystemExit(main())

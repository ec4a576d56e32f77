"""A whole gait cycle through the console in headless Chromium, as an operator does it: four
steps (each limb released, a foothold picked up-slope, confirmed, gripped) and a base move,
all from the Step tab and the status strip (no tab switch), against the real server on the
emulated chain and the scored synthetic field.

Every click and every number typed is an operator action; the test counts them per step and
prints them with the time per step (``bench/console.py --gait`` reads these lines and sets
them beside the paper's 3.8 minutes per step). Waits are on the robot's state, generous, and
no time is asserted: the machine may be busy.
"""

from __future__ import annotations

import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from playwright.sync_api import TimeoutError as PlaywrightTimeoutError

from app.console._cli_console import ConsoleSession
from app.console._demo import SimServer
from app.console._limbs_panel import LIMB_LABELS
from app.console._status_strip import STUCK_AFTER_S

pytestmark = [pytest.mark.browser, pytest.mark.slow, pytest.mark.gait, pytest.mark.timeout(1800)]
# Opt-in (`pytest -m gait`): a whole gait cycle through the UI on a shared 2-core host. It ran
# green here on 2026-12-17 (116 s, 5.75 actions and 21.6 s per step) once its waits read what
# the browser shows and it took the strip's ways out as an operator would; before that it had
# never passed. The default run (and CI) still deselects it: one green run is not a record.

GAIT_ORDER = ("limb_0", "limb_3", "limb_1", "limb_2")
"""Front-left, front-right, rear-left, rear-right: one limb at a time, the front ones first."""
STEP_TRIES_MM = ("40", "30", "50", "20", "60")
"""The up-slope distances an operator tries, in order, until a preview is feasible."""
WAIT_S = 300.0
HELD = frozenset({"verified", "gripped"})
"""A grip the robot counts on (verified by a pull test; 'gripped' from a pre-#11 robot)."""
MAX_WAYS_OUT = 6
"""How many times the operator takes a way out the strip offers before giving up."""


@dataclass
class StepLog:
    """One step's operator actions, wall time [s] and what happened."""

    what: str
    actions: int = 0
    seconds: float = 0.0
    notes: list[str] = field(default_factory=list)


class Operator:
    """Clicks and types in the page, counting each as one operator action."""

    def __init__(self, page: Any, console: ConsoleSession,
                 acks: list[tuple[str | None, bool, str]]) -> None:
        self.page = page
        self.console = console
        self.acks = acks
        self.log: StepLog | None = None
        self.step_mm = "40"
        """What the 'Step up-slope (mm)' box holds now (its default at first)."""

    def refusals(self) -> list[tuple[str | None, bool, str]]:
        return [a for a in self.acks if not a[1] and a[0] != "heartbeat"]

    def act(self, what: str) -> None:
        assert self.log is not None
        self.log.actions += 1
        self.log.notes.append(what)

    def click(self, name: str) -> None:
        self.act(f"click {name!r}")
        self.page.click_button(name)

    def click_if_there(self, name: str) -> bool:
        """Click a way-out button unless it went away first (the state it was offered for
        settled by itself as the operator reached for it: no action then)."""
        try:
            self.page.page.get_by_role("button", name=name).locator("visible=true").first \
                .click(timeout=10_000)
        except PlaywrightTimeoutError:
            return False
        self.act(f"click {name!r}")
        return True

    def type_number(self, label: str, value: str) -> None:
        self.act(f"type {value} in {label!r}")
        self.page.fill_number(label, value)

    def screen(self) -> str:
        return str(self.page.text())


def _waiter(wait_until: Any, op: Operator) -> Any:
    """``wait_until`` whose failure message shows the robot's state, the refusals and the
    screen as they are when it fails."""
    def wait(condition: Any, timeout_s: float, what: str) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if condition():
                return
            time.sleep(0.1)
        wait_until(lambda: True if condition() else False, 0.01, what,
                   f"{_state(op.console)}\nrefusals {op.refusals()}\nscreen:\n{op.screen()}")
    return wait


def _state(console: ConsoleSession) -> str:
    t = console.app.latest
    if t is None:
        return "no telemetry"
    return (f"t {t.time_s:.1f} s grips {[(g.limb, g.grip) for g in t.limbs]} "
            f"{t.primitive} event {t.last_event!r}")


def _grip(console: ConsoleSession, limb: str) -> str | None:
    t = console.app.latest
    return None if t is None else next((g.grip for g in t.limbs if g.limb == limb), None)


def _base(console: ConsoleSession) -> np.ndarray:
    t = console.app.latest
    assert t is not None and t.T_world_base is not None
    return np.asarray(t.T_world_base)[:3, 3].copy()


def _offered(console: ConsoleSession, key: str, limb: str) -> bool:
    """Whether the status strip offers way-out ``key`` for ``limb`` now."""
    button = console.app.strip.buttons[key]
    return bool(button.visible) and limb in str(button.label)


def _let_go(console: ConsoleSession, limb: str) -> bool:
    """Whether the strip says ``limb``'s new grip did not hold (its pull test failed: the
    robot opened it again, or it reads slipped)."""
    refusal = console.app.strip.state.refusal
    return refusal is not None and refusal.title in {f"Grip of {limb} did not hold",
                                                     f"Grip of {limb} does not hold"}


def _until_grip(op: Operator, wait: Any, limb: str, want: str) -> bool:
    """Wait for ``limb``'s grip to read ``want`` ('open' or held), taking the way out the
    status strip offers when the gripper is stuck (a host stall freezes a release half-way
    and the gripper closes again: Grip again, then Release; a stuck close: Grip again).
    False when a grip did not hold (the strip says so: pick another foothold)."""
    console = op.console
    held = HELD
    for _ in range(MAX_WAYS_OUT):
        def settled() -> bool:
            grip = _grip(console, limb)
            return ((grip == "open") if want == "open" else (grip in held)) \
                or (want != "open" and _let_go(console, limb)) \
                or _offered(console, "grip_again", limb) \
                or (want == "open" and _offered(console, "release_again", limb)
                    and not _offered(console, "grip_again", limb))
        refused = len(op.refusals())
        wait(lambda: settled() or len(op.refusals()) > refused, WAIT_S,
             f"{limb} {want} (or a way out offered)")
        grip = _grip(console, limb)
        if (grip == "open") if want == "open" else (grip in held):
            return True
        if want != "open" and _let_go(console, limb):
            return False
        if grip in {"opening", "closing"}:
            # Offered a way out for a slow gripper: a patient operator gives it as long
            # again to finish by itself (a loaded host makes a 2 s open take 6 s and more).
            since = time.monotonic()
            wait(lambda: time.monotonic() - since > STUCK_AFTER_S
                 or ((_grip(console, limb) == "open") if want == "open"
                     else (_grip(console, limb) in held)), WAIT_S, f"{limb} to settle")
            grip = _grip(console, limb)
            if (grip == "open") if want == "open" else (grip in held):
                return True
            if want == "open" and grip == "opening" and _offered(console, "release_again", limb):
                op.click_if_there(f"Release again ({limb})")  # finish opening it
                continue
        if len(op.refusals()) > refused and not _offered(console, "grip_again", limb):
            # Refused while the host stalled ('wait until the bus fault clears, then press
            # again'): do as the strip says.
            wait(lambda: console.app.latest is not None and not console.app.latest.faults,
                 WAIT_S, "the bus fault to clear")
            op.click(f"Release {limb}" if want == "open" else f"Grip {limb}")
            continue
        if not _offered(console, "grip_again", limb):
            op.click_if_there(f"Release again ({limb})")  # the release stopped half-way
            continue
        if not op.click_if_there(f"Grip again ({limb})"):
            continue
        if want == "open":
            # Closed again, or stuck again (another stall): then the loop takes the way out.
            since = time.monotonic()
            wait(lambda: _grip(console, limb) in held or (
                time.monotonic() - since > 2 * STUCK_AFTER_S
                and _offered(console, "grip_again", limb)), WAIT_S, f"{limb} closed again")
            if _grip(console, limb) in held:
                op.click(f"Release {limb}")
    pytest.fail(f"{limb} not {want} after {MAX_WAYS_OUT} ways out: {op.screen()}")


GRIP_TRIES = 3
"""How many footholds the operator tries for one step when a new grip does not hold."""


def _step(op: Operator, wait: Any, limb: str) -> None:
    console, page = op.console, op.page
    op.click(LIMB_LABELS[limb])
    op.click(f"Release {limb}")
    _until_grip(op, wait, limb, "open")
    page.wait_text("⚪ open", 30)  # the strip shows it: no tab switch
    for attempt in range(GRIP_TRIES):
        if attempt > 0:
            op.log.notes.append("the grip did not hold: another foothold")  # type: ignore[union-attr]
            if _grip(console, limb) != "open":  # it reads slipped: open it, as offered
                op.click_if_there(f"Release again ({limb})")
                _until_grip(op, wait, limb, "open")
        # Another distance first after a grip that did not hold (not the same rock again).
        if _foothold_and_grip(op, wait, limb, STEP_TRIES_MM[attempt:] + STEP_TRIES_MM[:attempt]):
            return
    pytest.fail(f"no grip of {limb} held after {GRIP_TRIES} footholds: {op.screen()}")


def _preview_on_screen(op: Operator) -> None:
    """Wait until the browser shows the preview the console holds now (viser sends the new
    text a moment after the console set it; the screen may still say 'checking…')."""
    content = op.console.app.teleop.preview.content
    m = re.search(r"\*\*Foothold for (\S+)\*\* at (\([^)]*\) m)", content)
    op.page.wait_text(f"Foothold for {m.group(1)} at {m.group(2)}" if m else "PREVIEW REFUSED",
                      30)


def _foothold_and_grip(op: Operator, wait: Any, limb: str, tries: tuple[str, ...]) -> bool:
    """Pick a feasible foothold (the distances ``tries`` in order), step, reach, grip;
    whether the grip held."""
    console, page = op.console, op.page
    for distance in tries:
        if distance != op.step_mm:
            op.type_number("Step up-slope (mm)", distance)
            op.step_mm = distance
        console.app.preview_shown.clear()
        op.click("Pick foothold up-slope of the foot")
        if not console.app.preview_shown.wait(60):
            continue  # no graspable point near that distance (a notification says so)
        _preview_on_screen(op)
        screen = op.screen()
        if console.app._preview_ok:
            break
        op.log.notes.append(f"{distance} mm not feasible")  # type: ignore[union-attr]
        assert "Next:" in screen, screen  # an infeasible preview says what to do
    else:
        pytest.fail(f"no feasible foothold for {limb}: {op.screen()}")
    assert re.search(r"FEASIBLE · (NOT )?GRASPABLE", op.screen()), op.screen()
    graspable = "FEASIBLE · GRASPABLE" in op.screen()
    op.click("Confirm step")
    if not graspable:
        op.click("Really step onto NOT graspable rock")
    page.wait_text("step ", 30)
    for _ in range(MAX_WAYS_OUT):
        wait(lambda: "reached the foothold" in console.app.teleop.preview.content
             or "stopped at" in console.app.teleop.preview.content, WAIT_S,
             f"{limb} at its foothold")
        if "reached the foothold" in console.app.teleop.preview.content:
            break
        op.click("Resume step")  # a stall stopped the swing short: the strip offers this
        wait(lambda: "stopped at" not in console.app.teleop.preview.content, 60,
             "the resumed step")
    page.wait_text("reached the foothold", 30)
    op.click(f"Grip {limb}")
    return _until_grip(op, wait, limb, "held")


def _base_move(op: Operator, wait: Any) -> float:
    console = op.console
    start = _base(console)
    op.click("Move base up-slope")
    wait(lambda: np.linalg.norm(_base(console) - start) > 0.015
         and console.app.latest is not None and console.app.latest.primitive is None,
         WAIT_S, "the base moved and settled")
    return float(np.linalg.norm(_base(console) - start))


def test_a_gait_cycle_through_the_ui_without_tab_switches(
    start_sim: Any, helpers: Any, open_page: Any, port: int, artifacts: Path,
) -> None:
    sim: SimServer = start_sim()
    wait_until, _grip_of, console_with_acks = helpers
    console, acks = console_with_acks(sim, port)
    logs: list[StepLog] = []
    try:
        page = open_page(console.url)
        page.wait_text("You control the robot", 60)
        op = Operator(page, console, acks)
        wait = _waiter(wait_until, op)
        wait(lambda: console.app.terrain.terrain is not None, WAIT_S, "the scored map")
        wait(lambda: all(_grip(console, limb) in HELD for limb in GAIT_ORDER), 120,
             "four grips at start")
        tabs_clicked = []
        original_tab = page.tab
        page.tab = lambda name: tabs_clicked.append(name) or original_tab(name)
        for limb in GAIT_ORDER:
            op.log = StepLog(f"step {limb}")
            t0 = time.monotonic()
            _step(op, wait, limb)
            op.log.seconds = time.monotonic() - t0
            logs.append(op.log)
        op.log = StepLog("base move up-slope")
        t0 = time.monotonic()
        moved = _base_move(op, wait)
        op.log.seconds = time.monotonic() - t0
        logs.append(op.log)
        page.settle(1.0)
        page.screenshot(artifacts / "teleop_gait_cycle.png")
        assert not tabs_clicked
        refusals = op.refusals()
        # Only refusals the strip explained and the operator got past (a stalled host).
        assert not [r for r in refusals if r[0] not in {"preview_foothold"}
                    and "no fresh servo readings" not in r[2]], refusals
    finally:
        console.close()
        for log in logs:
            print(f"gait: {log.what}: {log.actions} operator actions, {log.seconds:.1f} s "
                  f"({'; '.join(log.notes)})")
    steps = logs[:4]
    print(f"gait: per step mean {np.mean([s.actions for s in steps]):.2f} actions, "
          f"{np.mean([s.seconds for s in steps]):.1f} s; base moved {moved * 1000:.0f} mm "
          f"in {logs[4].actions} action(s)")
    assert all(s.actions >= 5 for s in steps)  # select, release, pick, confirm, grip

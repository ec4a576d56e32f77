"""The planner panel: foothold suggestions, a plan up the wall, and the supervised climb.

Always on screen above the tabs (a climb needs no tab switch): *Suggest footholds* asks the
server's planner for the best footholds of the selected limb and draws them on the map,
numbered and coloured by graspability score; *Take #k* (or a click on the marker) fills the
foothold preview with it, as a click on the rock would. *Plan climb* asks for a plan up the
slope by the number of centimetres typed, draws its footholds (numbered per step) and the base
path, and lists each step with its predicted margins. *Climb* runs the plan (``execute_plan``
``run``: the robot goes on by itself and pauses on any refusal, fault, slip or STOP);
*Pause*, *Resume* and *Abort* steer it. The progress (phase, steps done, centimetres climbed,
the step in hand) comes from telemetry, the reason of a pause in words.

Like every console panel it only builds protocol commands and hands them to ``send``.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
import viser

from app import protocol

from ._colormap import score_colors
from ._picking import pick_point_along_ray
from ._refusals import Advice, advise

__all__ = ["MARKER_RADIUS_M", "PLANNER_KINDS", "PlannerPanel", "phase_words", "plan_markdown",
           "planner_advice", "progress_markdown", "suggestions_markdown"]

logger = logging.getLogger(__name__)

PLANNER_KINDS = frozenset({"suggest_footholds", "plan_climb", "execute_plan", "plan_control"})
"""The commands this panel sends (their acks and refusals are shown here too)."""
MARKER_RADIUS_M = 0.012
"""Radius of a suggestion's marker [m]; a click ray passing this close takes it."""
SUGGESTION_COUNT = 3
DEFAULT_UP_CM = 30.0
MAX_STEPS = 12

PHASE_WORDS: dict[str, str] = {
    "idle": "planned, not started: press **Climb**",
    "waiting_confirmation": "waiting for your **Confirm next step**",
    "running": "🟢 **climbing**",
    "paused": "⏸ **PAUSED**",
    "done": "✔ **goal reached**",
    "aborted": "⏹ **aborted**: the robot stopped and holds",
}


def phase_words(phase: str) -> str:
    """A climb phase in words (an unknown phase by its own name)."""
    return PHASE_WORDS.get(phase, f"**{phase}**")


def _mm(value: float | None) -> str:
    return "—" if value is None else f"{value * 1000:.0f} mm"


def _cm(value_m: float) -> str:
    return f"{round(value_m * 100.0, 1) + 0.0:.1f} cm"  # + 0.0: never "-0.0"


def _nm(value: float | None) -> str:
    return "—" if value is None else f"{value:.2f} N·m"


def suggestions_markdown(answer: protocol.FootholdSuggestions) -> str:
    """The suggestions as a numbered table (score, progress, margins), or why there are none."""
    if not answer.options:
        return (f"**No foothold to suggest for {answer.limb}**: "
                f"{answer.reason or 'the planner found none'}.  \n**Next:** move the base up "
                "the slope, or pick a magenta ◆ by hand.")
    rows = [f"**Footholds for {answer.limb}** (best first; *Take #k* or click its marker):",
            "", "| # | score | up-slope | stability after | torque margin |",
            "| --- | --- | --- | --- | --- |"]
    for i, o in enumerate(answer.options, start=1):
        rows.append(f"| {i} | {o.graspability_score:.0f} % | {o.progress_m * 1000:+.0f} mm | "
                    f"{_mm(o.stability_after_m)} | {_nm(o.min_torque_margin_nm)} |")
    if answer.reason:
        rows.append(f"\n_{answer.reason}_")
    return "\n".join(rows)


def _step_line(number: int, step: protocol.PlannedStep) -> str:
    if step.kind == "base":
        d = np.asarray(step.displacement_world_m or (0.0, 0.0, 0.0), dtype=float)
        what = f"base moves {np.linalg.norm(d) * 1000:.0f} mm"
    else:
        score = ("" if step.graspability_score is None
                 else f" onto {step.graspability_score:.0f} % rock")
        what = f"{step.limb} steps{score}"
    return (f"| {number} | {what} | {_mm(step.stability_after_m)} | "
            f"{_nm(step.min_torque_margin_nm)} |")


def plan_markdown(plan: protocol.ClimbPlan) -> str:
    """The plan: its steps with the predicted margins, whether it reaches the goal, and why
    it stops short when it does."""
    swings = sum(1 for s in plan.steps if s.kind == "swing")
    bases = len(plan.steps) - swings
    if not plan.steps:
        return (f"**NO PLAN**: {plan.stopped_because or 'the planner found no step'}.  \n"
                "**Next:** move the base, pick a foothold by hand, or ask for a shorter climb.")
    head = ("reaches the goal" if plan.reached else
            f"stops short ({_mm(plan.remaining_m)} to go)")
    rows = [f"**Plan: {swings} steps and {bases} base moves**, {head}", "",
            "| # | step | stability after | torque margin |", "| --- | --- | --- | --- |"]
    rows += [_step_line(i, s) for i, s in enumerate(plan.steps, start=1)]
    if plan.stopped_because:
        rows.append(f"\n_planner: {plan.stopped_because}_")
    rows.append("\nPress **Climb** to run it (it pauses on any refusal, fault or slip).")
    return "\n".join(rows)


def progress_markdown(progress: protocol.ClimbProgress | None) -> str:
    """The supervised climb as telemetry reports it: phase, steps, centimetres, the step in
    hand, and why it paused."""
    if progress is None:
        return "_no climb planned_"
    lines = [f"climb: {phase_words(progress.phase)}  ",
             f"{progress.steps_done} steps done, climbed **{_cm(progress.climbed_m)}**"
             + ("" if progress.remaining_m is None
                else f", {_cm(progress.remaining_m)} to go") + "  "]
    if progress.current is not None:
        c = progress.current
        who = c.limb if c.kind == "swing" else "base"
        phase = f" ({progress.step_phase})" if progress.step_phase else ""
        lines.append(f"now: {c.kind} {who}{phase}  ")
    if progress.pause_reason and progress.phase in {"paused", "aborted", "done"}:
        lines.append(f"why: _{progress.pause_reason}_  ")
        if progress.phase == "paused":
            lines.append("**Next:** fix what it says (the status strip shows the grips), then "
                         "**Resume**; or **Abort**.  ")
    return "\n".join(lines)


def planner_advice(kind: str | None, code: str | None, message: str) -> Advice:
    """A refused planner command in an operator's words (the planner answers
    ``bad_command`` with its reason, which is no console bug)."""
    title = {"suggest_footholds": "Suggestion refused", "plan_climb": "Plan refused",
             "execute_plan": "Climb refused", "plan_control": "Climb control refused"
             }.get(kind or "", "Planner refused")
    if code == "bad_command" or code is None:
        if "no plan" in message:
            return Advice(title, "there is no plan to run yet", "press **Plan climb** first.",
                          (), message)
        if "already executing" in message:
            return Advice(title, "a climb is already running",
                          "press **Pause** or **Abort** first.", (), message)
        if "not paused" in message or "nothing to pause" in message:
            return Advice(title, "the climb is not in the state that button is for",
                          "read the climb's line: **Climb** starts, **Pause** stops, "
                          "**Resume** goes on after a pause.", (), message)
        if "nothing to abort" in message:
            return Advice(title, "no climb to abort", "nothing to do.", (), message)
        if "confirmation" in message:
            return Advice(title, "no step is waiting for a confirmation",
                          "only a climb started step by step waits for one.", (), message)
        return Advice(title, message or "the planner refused", "read its reason and retry.",
                      (), message)
    advice = advise(kind, code, message)
    return Advice(title, advice.why, advice.next, advice.way_out, advice.detail)


class PlannerPanel:
    """GUI handles, scene markers and callbacks of the planner (the app wires ``send``,
    ``limb_now`` and ``on_take``, which previews a taken suggestion like a click)."""

    def __init__(self, server: viser.ViserServer, send: Callable[[Any], str],
                 next_id: Callable[[], str], *, limb_now: Callable[[], str],
                 on_take: Callable[[str, npt.NDArray[np.float64]], None],
                 base_world: Callable[[], npt.NDArray[np.float64] | None],
                 order: float) -> None:
        self._server = server
        self._send = send
        self._next_id = next_id
        self._limb_now = limb_now
        self._on_take = on_take
        self._base_world = base_world
        self._lock = threading.Lock()
        self._suggest_id: str | None = None
        self._plan_id: str | None = None
        self.suggestions: protocol.FootholdSuggestions | None = None
        self.plan: protocol.ClimbPlan | None = None
        self.progress: protocol.ClimbProgress | None = None
        self._last_progress = ""
        gui = server.gui
        with gui.add_folder("Climb (planner)", order=order):
            self.up_cm = gui.add_number("Climb up (cm)", DEFAULT_UP_CM, min=1.0,
                                        max=protocol.MAX_CLIMB_GOAL_M * 100.0, step=1.0)
            self.suggest_button = gui.add_button("Suggest footholds", icon=viser.Icon.BULB,
                                                 hint="The best footholds for the selected "
                                                      "limb, drawn numbered on the map.")
            self.take_buttons = gui.add_button_group(
                "Take suggestion", tuple(f"Take #{i}" for i in range(1, SUGGESTION_COUNT + 1)),
                visible=False)
            self.suggest_text = gui.add_markdown("")
            self.goal_buttons = gui.add_button_group("Goal", ("Pick on the map", "Clear"),
                                                     hint="Climb to a point you click, "
                                                          "instead of up by the cm typed.")
            self.goal_text = gui.add_markdown("goal: up by the cm typed")
            self.plan_button = gui.add_button("Plan climb", icon=viser.Icon.ROUTE)
            self.plan_text = gui.add_markdown("")
            self.climb_button = gui.add_button("Climb", color="green",
                                               icon=viser.Icon.PLAYER_PLAY, disabled=True,
                                               hint="Run the plan; it pauses on any refusal, "
                                                    "fault, slip or STOP.")
            self.step_button = gui.add_button("Climb step by step", disabled=True,
                                              hint="Each step waits for Confirm next step.")
            self.confirm_button = gui.add_button("Confirm next step", color="green",
                                                 visible=False)
            self.controls = gui.add_button_group("Climb control", ("Pause", "Resume", "Abort"),
                                                 visible=False)
            self.progress_text = gui.add_markdown("_no climb planned_")
            self.refusal_text = gui.add_markdown("")
        self.goal_world: npt.NDArray[np.float64] | None = None
        self._goal_armed = False
        self.goal_buttons.on_click(self._on_goal_button)
        self.suggest_button.on_click(self._on_suggest)
        self.take_buttons.on_click(self._on_take_button)
        self.plan_button.on_click(self._on_plan)
        self.climb_button.on_click(self._on_climb)
        self.controls.on_click(self._on_control)
        self.step_button.on_click(self._on_step_mode)
        self.confirm_button.on_click(self._on_confirm)

    # -------------------------------------------------------------- commands
    def _up_m(self) -> float:
        return float(np.clip(float(self.up_cm.value) / 100.0, 0.01, protocol.MAX_CLIMB_GOAL_M))

    def suggest(self, limb: str | None = None) -> str:
        """Ask for the best footholds of ``limb`` (default: the selected one, read now)."""
        limb = limb or self._limb_now()
        message_id = self._next_id()
        with self._lock:
            self._suggest_id = message_id
        self.suggest_text.content = f"_asking the planner for {limb}'s footholds…_"
        return self._send(protocol.SuggestFootholds(
            id=message_id, limb=limb, up_m=self._up_m(),  # type: ignore[arg-type]
            count=SUGGESTION_COUNT))

    def plan_climb(self) -> str:
        """Ask for a plan to the goal picked on the map, else up the slope by the cm typed."""
        message_id = self._next_id()
        with self._lock:
            self._plan_id = message_id
            self.plan = None
            goal = self.goal_world
        self.climb_button.disabled = self.step_button.disabled = True
        if goal is not None:
            self.plan_text.content = "_planning to the goal picked on the map…_"
            return self._send(protocol.PlanClimb(
                id=message_id, goal_world_m=tuple(float(c) for c in goal),  # type: ignore[arg-type]
                max_steps=MAX_STEPS))
        self.plan_text.content = f"_planning {self._up_m() * 100:.0f} cm up…_"
        return self._send(protocol.PlanClimb(id=message_id, up_m=self._up_m(),
                                             max_steps=MAX_STEPS))

    def _on_goal_button(self, event: viser.GuiEvent) -> None:
        if str(event.target.value) == "Clear":
            self.set_goal(None)
        else:
            self.arm_goal()

    def arm_goal(self) -> None:
        """The next click on the map sets the climb's goal (not a foothold)."""
        with self._lock:
            self._goal_armed = True
        self.goal_text.content = "**click the map where the robot should climb to**"

    def take_goal_click(self, point: npt.ArrayLike) -> bool:
        """A map click while the goal is armed sets it; False (nothing done) otherwise."""
        with self._lock:
            if not self._goal_armed:
                return False
            self._goal_armed = False
        self.set_goal(point)
        return True

    def set_goal(self, point: npt.ArrayLike | None) -> None:
        """Climb to ``point`` [m, W] (None: up by the centimetres typed)."""
        with self._lock:
            self._goal_armed = False
            self.goal_world = None if point is None else np.asarray(
                point, dtype=np.float64).reshape(3).copy()
            goal = self.goal_world
        if goal is None:
            self._server.scene.remove_by_name("/planner/goal")
            self.goal_text.content = "goal: up by the cm typed"
            return
        with self._server.atomic():
            self._server.scene.add_icosphere("/planner/goal", radius=0.012,
                                             color=(0, 170, 255), position=goal)
            self._server.scene.add_label("/planner/goal/label", "climb goal",
                                         position=(0.0, 0.0, 0.025))
        self.goal_text.content = (f"goal: **the point picked** ({goal[0]:+.3f}, {goal[1]:+.3f}, "
                                  f"{goal[2]:+.3f}) m; *Clear* to climb by the cm typed")

    def climb(self, mode: str = "run") -> str:
        """Run the last plan (``run``: continuous, supervised)."""
        self.refusal_text.content = ""
        return self._send(protocol.ExecutePlan(id=self._next_id(), mode=mode))  # type: ignore[arg-type]

    def control(self, action: str) -> str:
        """``pause``, ``resume``, ``abort`` (or ``confirm`` in step mode)."""
        self.refusal_text.content = ""
        return self._send(protocol.PlanControl(id=self._next_id(), action=action))  # type: ignore[arg-type]

    def _on_suggest(self, _event: viser.GuiEvent) -> None:
        self.suggest()

    def _on_plan(self, _event: viser.GuiEvent) -> None:
        self.plan_climb()

    def _on_climb(self, _event: viser.GuiEvent) -> None:
        self.climb()

    def _on_step_mode(self, _event: viser.GuiEvent) -> None:
        self.climb("step")

    def _on_confirm(self, _event: viser.GuiEvent) -> None:
        self.control("confirm")

    def _on_control(self, event: viser.GuiEvent) -> None:
        self.control(str(event.target.value).lower())

    def _on_take_button(self, event: viser.GuiEvent) -> None:
        self.take(int(str(event.target.value).rsplit("#", 1)[1]) - 1)

    def take(self, index: int) -> bool:
        """Fill the foothold with suggestion ``index`` (0-based); False if there is none."""
        with self._lock:
            answer = self.suggestions
        if answer is None or not 0 <= index < len(answer.options):
            return False
        point = np.asarray(answer.options[index].point_world_m, dtype=np.float64)
        self._on_take(answer.limb, point)
        return True

    def suggestion_hit(self, ray_origin: npt.ArrayLike,
                       ray_direction: npt.ArrayLike) -> int | None:
        """The suggestion whose marker a click ray passes through (None: none)."""
        with self._lock:
            answer = self.suggestions
        if answer is None or not answer.options:
            return None
        points = np.asarray([o.point_world_m for o in answer.options], dtype=np.float64)
        return pick_point_along_ray(points, ray_origin, ray_direction,
                                    radius_m=MARKER_RADIUS_M)

    # -------------------------------------------------------------- server answers
    def on_ack(self, ack: protocol.Ack, kind: str | None) -> None:
        """A planner command's answer: a refusal is shown here in words."""
        if ack.accepted:
            return
        advice = planner_advice(kind, ack.code, ack.message)
        text = "❌ " + advice.markdown()
        if kind == "suggest_footholds":
            self.suggest_text.content = text
        elif kind == "plan_climb":
            self.plan_text.content = text
        self.refusal_text.content = text

    def on_suggestions(self, answer: protocol.FootholdSuggestions) -> None:
        """Draw the suggestions (numbered, coloured by score) and list them."""
        with self._lock:
            if answer.id != self._suggest_id:
                return
            self.suggestions = answer
        self.clear_suggestions(keep_answer=True)
        colors = score_colors([o.graspability_score for o in answer.options])
        with self._server.atomic():
            for i, option in enumerate(answer.options, start=1):
                name = f"/planner/suggestions/s{i}"
                self._server.scene.add_icosphere(
                    name, radius=MARKER_RADIUS_M * 0.6, color=colors[i - 1],
                    position=np.asarray(option.point_world_m, dtype=np.float64))
                self._server.scene.add_label(f"{name}/label",
                                             f"#{i} {option.graspability_score:.0f} %",
                                             position=(0.0, 0.0, 0.02))
        self.take_buttons.visible = bool(answer.options)
        self.suggest_text.content = suggestions_markdown(answer)

    def clear_suggestions(self, *, keep_answer: bool = False) -> None:
        """Remove the suggestion markers (a new selection, a new answer)."""
        self._server.scene.remove_by_name("/planner/suggestions")
        if not keep_answer:
            with self._lock:
                self.suggestions = None
            self.take_buttons.visible = False
            self.suggest_text.content = ""

    def on_plan(self, plan: protocol.ClimbPlan) -> None:
        """Draw the plan (numbered footholds, the base path) and list its steps."""
        with self._lock:
            if plan.id != self._plan_id:
                return
            self.plan = plan
        self._draw_plan(plan)
        self.plan_text.content = plan_markdown(plan)
        self.climb_button.disabled = self.step_button.disabled = not plan.steps

    def _draw_plan(self, plan: protocol.ClimbPlan) -> None:
        scene = self._server.scene
        scene.remove_by_name("/planner/plan")
        base: list[npt.NDArray[np.float64]] = []
        with self._server.atomic():
            for n, step in enumerate(plan.steps, start=1):
                if step.kind == "swing" and step.point_world_m is not None:
                    p = np.asarray(step.point_world_m, dtype=np.float64)
                    name = f"/planner/plan/step_{n}"
                    scene.add_icosphere(name, radius=0.007, color=(0, 170, 255), position=p)
                    scene.add_label(f"{name}/label", f"{n} {step.limb}",
                                    position=(0.0, 0.0, 0.015))
                elif step.kind == "base" and step.displacement_world_m is not None:
                    base.append(np.asarray(step.displacement_world_m, dtype=np.float64))
            start = self._base_world()
            if base and start is not None:  # the base path, from where the base is now
                path = np.cumsum(np.vstack([np.asarray(start, dtype=np.float64), *base]),
                                 axis=0)
                segments = np.stack([path[:-1], path[1:]], axis=1).astype(np.float32)
                scene.add_line_segments("/planner/plan/base_path", segments,
                                        colors=(0, 170, 255), thickness=0.004)

    # -------------------------------------------------------------- telemetry
    def update(self, telemetry: protocol.Telemetry) -> None:
        """Show the climb's progress and offer the buttons its phase allows."""
        progress = telemetry.climb
        with self._lock:
            self.progress = progress
        text = progress_markdown(progress)
        if text != self._last_progress:
            self.progress_text.content = text
            self._last_progress = text
        active = progress is not None and progress.phase in {
            "running", "waiting_confirmation", "paused"}
        if self.controls.visible != active:
            self.controls.visible = active
        busy = progress is not None and progress.phase in {"running", "waiting_confirmation"}
        with self._lock:
            planned = self.plan is not None and bool(self.plan.steps)
        disabled = busy or not planned
        if self.climb_button.disabled != disabled:
            self.climb_button.disabled = disabled
            self.step_button.disabled = disabled
        waiting = progress is not None and progress.phase == "waiting_confirmation"
        if self.confirm_button.visible != waiting:
            self.confirm_button.visible = waiting

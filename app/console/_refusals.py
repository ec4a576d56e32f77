"""Every refusal in an operator's words: why, and what to press next (the one place for it).

The server answers a refused command with a machine code (``app.protocol.RefusalCode``, the
robot's own ``robot.control.commands.RefusalCode``, the lease's ``bad_token``/``lease_taken``
and the console's ``not_connected``) and a message written for the log. The console shows
:func:`advise`'s words instead, keeping the robot's message as the detail, and offers the
way out it names as a button (:data:`WAY_OUT_LABELS`). Faults get the same treatment in
:func:`fault_advice`: a host that fell behind is not a servo to reboot.
"""

from __future__ import annotations

from dataclasses import dataclass

from app import protocol

__all__ = ["WAY_OUT_LABELS", "Advice", "advise", "command_words", "fault_advice"]

COMMAND_WORDS: dict[str, str] = {
    "set_foothold": "Step", "preview_foothold": "Foothold preview", "jog_limb": "Jog",
    "move_base": "Base move", "grip": "Grip", "release": "Release", "stop": "Stop",
    "torque_off": "Torque off", "torque_on": "Torque on", "reboot_joint": "Reboot",
    "select_swing_limb": "Swing limb selection", "take_control": "Take control",
    "heartbeat": "Heartbeat", "pull_test": "Pull test",
    "suggest_footholds": "Foothold suggestion", "plan_climb": "Climb plan",
    "execute_plan": "Climb", "plan_control": "Climb control",
}

WAY_OUT_LABELS: dict[str, str] = {
    "take_control": "Take control",
    "grip_again": "Grip again",
    "release_again": "Release again",
    "torque_on": "Torque on",
    "resume_step": "Resume step",
}
"""The buttons a refusal or a stuck state may offer (key -> label on screen)."""


@dataclass(frozen=True)
class Advice:
    """What the operator reads about a refusal (or a fault) and the way out it offers.

    ``title`` names the command and limb; ``why`` says what stands in the way; ``next`` says
    what to press; ``way_out`` are keys of :data:`WAY_OUT_LABELS` offered as buttons;
    ``detail`` is the robot's own message (kept: it has the figures).
    """

    title: str
    why: str
    next: str
    way_out: tuple[str, ...] = ()
    detail: str = ""

    def markdown(self) -> str:
        """One block: the title in bold, why, **Next:** what to press, the robot's words."""
        text = f"**{self.title}**: {self.why}  \n**Next:** {self.next}"
        if self.detail:
            text += f"  \n_robot: {self.detail}_"
        return text


def command_words(kind: str | None) -> str:
    """A command type in words (``release`` -> ``Release``)."""
    return COMMAND_WORDS.get(kind or "", kind or "Command")


def _gripper_words(limb: str, message: str) -> tuple[str, str, tuple[str, ...]] | None:
    """Why/next/way-out when the message says the gripper is closing or opening."""
    if "closing" in message:
        return (f"{limb}'s gripper is closing (or stuck closing: a stall leaves it there)",
                "press **Grip again** to finish closing it; once it grips, **Release** it "
                "to swing. If it does not move, press **Release again**.",
                ("grip_again", "release_again"))
    if "opening" in message or "gripper is still moving" in message:
        return (f"{limb}'s gripper is still moving",
                "wait until the status strip shows it open or gripping; if it stays "
                "opening, press **Release again** or **Grip again**.",
                ("release_again", "grip_again"))
    return None


def advise(  # noqa: PLR0911, PLR0912 (one table of cases, read top to bottom)
    kind: str | None, code: str | None, message: str, limb: str | None = None
) -> Advice:
    """The operator's words for a refused ``kind`` command with ``code`` and the robot's
    ``message``; ``limb`` is the limb the command was for (None for base, stop, ...)."""
    what = command_words(kind)
    who = limb or "the limb"
    title = f"{what} refused" + (f" ({limb})" if limb else "")

    def out(why: str, next_: str, way_out: tuple[str, ...] = ()) -> Advice:
        return Advice(title, why, next_, way_out, message)

    code = code or ""
    if code in {"no_lease", protocol.RefusalCode.NO_LEASE}:
        return out("this console is only watching; one console at a time commands the robot",
                   "press **Take control**.", ("take_control",))
    if code == "lease_taken":
        return out("another console controls the robot",
                   "ask its operator to close it, then press **Take control**.",
                   ("take_control",))
    if code == "bad_token":
        return out("this console's token is not the one the robot server printed",
                   "restart the console with `--token` and the server's token.")
    if code == "not_connected":
        return out("the console is not connected to the robot; nothing was sent",
                   "wait until the top line says *You control the robot*, then press again.")
    if code in {"robot_unavailable", "not_running"}:
        return out("the robot is not running", "restart the robot server (`limbero serve`).")
    if code == "busy" and kind not in {"grip", "release"} and "gripper" not in message:
        if "queue" in message or not message:
            return out("the robot has too many commands waiting", "press again in a moment.")
        return out("another motion is running",
                   "wait for it to finish (the status strip shows its progress) or press "
                   "**STOP**.")
    if code in {"busy", "limb_gripping", "limb_not_gripping"}:
        gripper = _gripper_words(who, message)
        if gripper is not None:
            return out(*gripper)
    if code == "limb_gripping":
        if kind == "grip":
            return out(f"{who} already grips the rock; nothing to do",
                       f"to move {who}, press **Release** first.")
        return out(f"{who} holds the rock: a gripping foot cannot swing or jog",
                   f"press **Release** ({who}) first.")
    if code == "limb_not_gripping":
        return out(f"{who} is open, so there is nothing to release",
                   "pick a foothold (click a magenta ◆ or *Pick foothold up-slope*), confirm, "
                   "then **Grip**.")
    if code == "limb_not_selected":
        return out(f"the robot had another swing limb selected than {who}",
                   "press the command again (it selects the limb first).")
    if code == "too_few_grips":
        if kind == "move_base":
            return out("the base moves only while all four grippers grip",
                       "**Grip** every limb the status strip shows open or closing, then "
                       "move the base.")
        return out("too few grips would be left holding the robot",
                   "grip the open limbs first (the status strip shows which); release one "
                   "limb at a time.")
    if code == "stability":
        return out("the robot would be too close to tumbling off the wall (stability margin "
                   "below the limit)",
                   "step to a foothold nearer the body, or move the base toward the middle "
                   "of the feet first.")
    if code == "torque_limit":
        return out("a joint would be loaded past its safe torque",
                   "pick a foothold nearer the shoulder, or move the base closer to the feet "
                   "first.")
    if code in {"inside_terrain", "off_scan"}:
        where = "inside the rock" if code == "inside_terrain" else "off the scanned map"
        return out(f"that foothold lies {where}",
                   "pick a point on the drawn rock (a magenta ◆ is safest).")
    if code == "terrain_clearance":
        return out("the body would come too close to the rock or the wall on the way",
                   "move the base a shorter way, or along the wall rather than into it.")
    if code in {"unreachable", "joint_limit"}:
        return out(f"{who}'s foot cannot get there", "pick a foothold nearer the foot.")
    if code == "too_fast":
        return out("that speed is above the robot's limit", "lower the speed and press again.")
    if code == "torque_off":
        return out("torque is off, so nothing can move",
                   "press **Torque on** (it holds the present positions).", ("torque_on",))
    if code == "fault" and ("no fresh servo readings" in message or "fault on bus" in message):
        return out("the robot has not read its servos for a while (the host or the bus fell "
                   "behind), so motion waits",
                   "wait until the strip lists the bus fault as cleared, then press the command "
                   "again; nothing to reboot.")
    if code == "fault":
        return out("a servo fault stops every motion",
                   "read the fault in the status strip; reboot that servo (Faults tab) once "
                   "the other limbs hold.")
    if code == "not_confirmed":
        return out("cutting torque needs a deliberate confirmation",
                   "tick *I mean it: cut torque* first.")
    if code == "internal_error":
        return out("the robot could not work this foothold out",
                   "pick another point; tell the developers if it happens again.")
    if code in {"malformed", "unknown_type", "invalid_value", "bad_command", "unknown_limb",
                "unknown_joint", "hello_required", "wrong_version"}:
        return out("the console sent something the robot does not accept (a console bug)",
                   "nothing moved; press STOP if anything does, and report it.")
    return out(message or "the robot refused", "read the robot's reason below and retry.")


_SERVO_FAULTS = frozenset({"overload", "overheating", "electrical shock", "motor encoder",
                           "input voltage"})


def fault_advice(fault: protocol.FaultReport) -> Advice:
    """A fault in words: what it is, and the way back (a reboot only for a servo's own)."""
    flags = {f.strip() for f in fault.code.split(",")}
    if fault.source == "bus" or "no fresh servo readings" in fault.code:
        return Advice(f"Fault: {fault.source}",
                      "the robot has not read its servos for a while (the host or the bus "
                      "fell behind); the robot froze and holds",
                      "wait: it clears when readings come back; nothing to reboot. If it "
                      "stays, check the servo cable and power.", (), fault.message)
    if "fall" in flags:
        return Advice(f"Fault: {fault.source}",
                      "the robot detected a fall (its base dropped onto the safety rope); it "
                      "froze and holds",
                      "check each limb's grip on the strip; Grip again every limb shown open "
                      "or SLIPPED before moving anything.", (), fault.message)
    if "grip_slipped" in flags:
        return Advice(f"Fault: {fault.source}",
                      f"{fault.source}'s grip slipped and no longer counts; the robot froze",
                      f"press Release again ({fault.source}), then step it onto a graspable "
                      "point (a magenta ◆) and grip.", (), fault.message)
    if fault.source in protocol.JOINT_NAMES and flags & _SERVO_FAULTS:
        limb = fault.source.rsplit("_", 1)[0]
        return Advice(f"Fault: {fault.source}", f"the servo reports {', '.join(sorted(flags))}"
                      f"; the robot froze and holds",
                      f"reboot {fault.source} (Faults tab) once the other limbs carry "
                      f"{limb}'s load.", (), fault.message)
    return Advice(f"Fault: {fault.source}", fault.code or "the robot stopped",
                  "read the detail; the robot froze and holds.", (), fault.message)

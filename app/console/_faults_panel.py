"""Active faults, and a reboot that says what it will do before it does it."""

from __future__ import annotations

import logging
from collections.abc import Callable

import viser

from app import protocol

logger = logging.getLogger(__name__)


def joint_of(fault: protocol.FaultReport) -> str | None:
    """The servo a fault names (its ``source``), or None for a fault of no one servo."""
    return fault.source if fault.source in protocol.JOINT_NAMES else None


def reboot_explanation(joint: str) -> str:
    """What a reboot of ``joint`` does, in the operator's words."""
    limb = joint.rsplit("_", 1)[0]
    return (
        f"Reboot **{joint}**: the servo restarts and forgets its goal; the server restores "
        f"its operating mode, limits and goal position, then turns torque back on. Allowed "
        f"only while the other limbs carry {limb}'s load; the robot does not move meanwhile."
    )


class FaultsPanel:
    """Lists faults; a dropdown of faulted servos and a Reboot button (when ``on_reboot``
    is given: in playback the panel only shows)."""

    def __init__(self, server: viser.ViserServer,
                 on_reboot: Callable[[str], None] | None = None) -> None:
        self._on_reboot = on_reboot
        self.listing = server.gui.add_markdown("no faults")
        self.joint = server.gui.add_dropdown("Faulted servo", ("(none)",), visible=False)
        self.explain = server.gui.add_markdown("", visible=False)
        self.reboot = server.gui.add_button("Reboot servo", color="orange", visible=False,
                                            icon=viser.Icon.REFRESH)
        self.joint.on_update(self._on_joint)
        self.reboot.on_click(self._on_click)
        self._last: tuple[tuple[str, str, str], ...] = ()

    def update(self, faults: tuple[protocol.FaultReport, ...]) -> None:
        """Show ``faults`` (nothing sent to the browser when they did not change)."""
        key = tuple((f.source, f.code, f.message) for f in faults)
        if key == self._last:
            return
        self._last = key
        if not faults:
            self.listing.content = "no faults"
        else:
            self.listing.content = "\n".join(
                f"- **{f.source}** ({f.code}): {f.message}" for f in faults
            )
        joints = tuple(dict.fromkeys(j for f in faults if (j := joint_of(f)) is not None))
        can_reboot = bool(joints) and self._on_reboot is not None
        if joints:
            self.joint.options = joints
            if self.joint.value not in joints:
                self.joint.value = joints[0]  # type: ignore[misc]
            self._show_explanation(str(self.joint.value))
        self.joint.visible = can_reboot
        self.explain.visible = can_reboot
        self.reboot.visible = can_reboot

    def _show_explanation(self, joint: str) -> None:
        self.explain.content = reboot_explanation(joint)
        self.reboot.label = f"Reboot {joint}"

    def _on_joint(self, _event: viser.GuiEvent) -> None:
        if self.joint.value in protocol.JOINT_NAMES:
            self._show_explanation(str(self.joint.value))

    def _on_click(self, _event: viser.GuiEvent) -> None:
        joint = str(self.joint.value)
        if self._on_reboot is not None and joint in protocol.JOINT_NAMES:
            self._on_reboot(joint)

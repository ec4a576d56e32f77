"""Per-limb grip state and contact, in words and colour."""

from __future__ import annotations

import viser

from app import protocol

LIMB_LABELS: dict[str, str] = {
    "limb_0": "0 front-left", "limb_1": "1 rear-left",
    "limb_2": "2 rear-right", "limb_3": "3 front-right",
}
GRIP_WORDS: dict[str, str] = {
    "gripped": "**gripping**", "closing": "closing…", "opening": "opening…",
    "open": "open", "slipping": "**SLIPPING**", "unknown": "unknown",
    # grip belief (branch belief, #11)
    "verified": "**verified**", "unverified": "unverified (pull test…)",
    "slipped": "**SLIPPED**",
}


def limbs_markdown(telemetry: protocol.Telemetry) -> str:
    """A table: limb, grip, contact, and which limb swings."""
    rows = ["| limb | grip | contact |", "| --- | --- | --- |"]
    for limb in telemetry.limbs:
        name = LIMB_LABELS.get(limb.limb, limb.limb)
        if limb.limb == telemetry.swing_limb:
            name = f"**{name} (swing)**"
        rows.append(
            f"| {name} | {GRIP_WORDS.get(limb.grip, limb.grip)} | "
            f"{'yes' if limb.contact else 'no'} |"
        )
    margin = telemetry.stability_margin_m
    rows.append("")
    rows.append(
        "stability margin: **n/a**" if margin is None
        else f"stability margin: **{margin * 1000:.0f} mm**"
        + (" (UNSTABLE)" if margin <= 0 else "")
    )
    if telemetry.primitive is not None:
        p = telemetry.primitive
        rows.append(f"  \nmoving: {p.name} {p.limb or ''} {p.progress * 100:.0f} %")
    return "\n".join(rows)


class LimbsPanel:
    """One markdown block, rewritten when the limb states change."""

    def __init__(self, server: viser.ViserServer) -> None:
        self.table = server.gui.add_markdown("_waiting for telemetry_")
        self._last = ""

    def update(self, telemetry: protocol.Telemetry) -> None:
        """Show ``telemetry``'s limbs (no message sent when nothing changed)."""
        text = limbs_markdown(telemetry)
        if text != self._last:
            self.table.content = text
            self._last = text

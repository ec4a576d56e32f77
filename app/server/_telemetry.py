"""Robot snapshots to protocol telemetry (the robot's dataclasses never go on the wire)."""

from __future__ import annotations

import math
from typing import Any, cast

from app import protocol
from robot.control import FootholdPreview, RobotState

__all__ = ["fault_reports", "preview_message", "telemetry_from_state"]

_GRIP_STATES: frozenset[str] = frozenset(protocol.GRIP_STATES)
"""What the wire can name; any other robot grip state goes out as ``unknown``."""


def _finite_or_none(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _finite(value: float) -> float:
    """Telemetry carries numbers; a NaN reading (no reply yet) goes out as 0."""
    return float(value) if math.isfinite(value) else 0.0


def fault_reports(state: RobotState) -> tuple[protocol.FaultReport, ...]:
    """The active faults, sorted by source (servo name or ``safety``)."""
    reports = []
    for source, flags in sorted(state.faults.items()):
        if not flags:
            continue
        reports.append(protocol.FaultReport(
            source=source, code=",".join(flags),
            message=f"{source}: {', '.join(flags)} (reboot the servo once its limb is unloaded)"))
    for source, words in sorted(state.alerts.items()):  # grip belief (branch belief): slips
        reports.append(protocol.FaultReport(
            source=source, code="fall" if source == "base" else "grip_slipped", message=words))
    return tuple(reports)


def telemetry_from_state(state: RobotState, *, seq: int, time_s: float,
                         swing_limb: str | None, controlled: bool) -> protocol.Telemetry:
    """One :class:`app.protocol.Telemetry` frame from a robot snapshot."""
    joints = tuple(
        protocol.JointTelemetry(
            name=j.name, position_rad=_finite(j.position_rad),
            velocity_rad_s=_finite(j.velocity_rad_s), current_a=_finite(j.current_a),
            torque_nm=_finite(j.torque_nm), torque_limit_nm=_finite_or_none(j.torque_limit_nm),
            torque_margin_nm=_finite_or_none(j.torque_margin_nm),
            temperature_c=_finite_or_none(j.temperature_c), power_w=_finite_or_none(j.power_w),
            torque_enabled=j.torque_enabled, fault=",".join(j.fault) or None)
        for j in state.joints.values()
    )
    limbs = tuple(
        protocol.LimbTelemetry(
            limb=cast(protocol.LimbName, limb.limb), contact=limb.contact,
            grip=cast(protocol.GripState, limb.grip if limb.grip in _GRIP_STATES else "unknown"),
            foot_world_m=tuple(_finite(c) for c in limb.foot_world),  # type: ignore[arg-type]
            # grip belief (branch belief, issue #11)
            bite=limb.bite, pull_test=cast(protocol.PullTestResult | None, limb.pull_test),
            grip_reason=limb.grip_reason, drift_m=_finite_or_none(limb.drift_m))
        for limb in state.limbs.values()
    )
    primitive = None
    if state.primitive is not None:
        primitive = protocol.PrimitiveStatus(
            name=state.primitive.name if not state.primitive.phase
            else f"{state.primitive.name}:{state.primitive.phase}",
            limb=state.primitive.limb,
            progress=min(1.0, max(0.0, _finite(state.primitive.progress))),
            detail=state.primitive.detail)
    pose: Any = tuple(tuple(float(v) for v in row) for row in state.T_world_base)
    swing = state.swing_limb if state.swing_limb is not None else swing_limb
    return protocol.Telemetry(
        seq=seq, time_s=time_s, joints=joints, power_total_w=_finite_or_none(state.total_power_w),
        faults=fault_reports(state), T_world_base=pose, limbs=limbs,
        stability_margin_m=_finite_or_none(state.stability_margin_m), primitive=primitive,
        swing_limb=cast(protocol.LimbName | None, swing), controlled=controlled,
        last_event=state.last_event)


def preview_message(message_id: str, preview: FootholdPreview) -> protocol.FootholdPreview:
    """The wire form of a robot foothold preview, answering request ``message_id``."""
    margins = {k: float(v) for k, v in preview.torque_margins_nm.items() if math.isfinite(v)}
    return protocol.FootholdPreview(
        id=message_id, limb=cast(protocol.LimbName, preview.limb),
        point_world_m=preview.point_world, reachable=preview.reachable,
        feasible=preview.feasible, code=None if preview.code == "ok" else preview.code,
        message=preview.reason,
        joint_positions_rad=preview.joint_positions_rad,
        graspability_score=_finite_or_none(preview.graspability), graspable=preview.graspable,
        stability_margin_m=_finite_or_none(preview.stability_margin_m),
        min_torque_margin_nm=_finite_or_none(preview.min_torque_margin_nm),
        torque_margins_nm=margins or None)

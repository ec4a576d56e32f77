"""``/api/robot``: the robot description and its URDF (what the console draws)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter
from fastapi.responses import Response

from app.server._deps import RobotDep
from robot.urdf import build_urdf

__all__ = ["router"]

router = APIRouter(prefix="/api/robot", tags=["robot"])


@router.get("/description")
def description(robot: RobotDep) -> dict[str, Any]:
    """The robot description (limbs, joints, grippers, bus, masses) as JSON."""
    result: dict[str, Any] = robot.description.model_dump(mode="json")
    return result


@router.get("/urdf", response_class=Response)
def urdf(robot: RobotDep) -> Response:
    """The URDF built from the description (primitive geometry)."""
    return Response(build_urdf(robot.description), media_type="application/xml")

"""``/api/robot``: the robot description and its URDF (what the console draws)."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import Response

from app.server._deps import RobotDep
from robot import RobotDescription
from robot.urdf import build_urdf

__all__ = ["router"]

router = APIRouter(prefix="/api/robot", tags=["robot"])


@router.get("/description", response_model=RobotDescription)
def description(robot: RobotDep) -> RobotDescription:
    """The robot description (limbs, joints, grippers, bus, masses) as JSON."""
    return robot.description


@router.get("/urdf", response_class=Response, responses={200: {
    "content": {"application/xml": {"schema": {"type": "string"}}},
    "description": "The URDF (XML text)."}})
def urdf(robot: RobotDep) -> Response:
    """The URDF built from the description (primitive geometry)."""
    return Response(build_urdf(robot.description), media_type="application/xml")

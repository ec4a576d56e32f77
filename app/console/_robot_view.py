"""The robot in the scene: URDF posed from telemetry, gravity, support polygon, margin."""

from __future__ import annotations

import io
import logging

import numpy as np
import numpy.typing as npt
import viser
import viser.transforms as vtf
from viser.extras import ViserUrdf

from app import protocol

from ._support import polygon_segments, support_polygon_order

logger = logging.getLogger(__name__)

GRAVITY_WORLD = np.array([0.0, 0.0, -9.81])
"""W's gravity (docs/architecture.md); the scan frame of the robot's terrain is W."""

ROBOT_RGBA = (0.45, 0.52, 0.68, 0.45)
"""The robot's colour and opacity: see-through, so nothing it stands over is hidden."""
SUPPORT_RGB = (0, 200, 80)
UNSTABLE_RGB = (230, 30, 30)
GRIP_RGB: dict[str, tuple[int, int, int]] = {
    "gripped": (0, 170, 60), "closing": (240, 170, 0), "opening": (240, 170, 0),
    "open": (120, 120, 120), "slipping": (230, 30, 30), "unknown": (160, 60, 200),
    # grip belief (branch belief, #11): the robot's vocabulary now
    "verified": (0, 170, 60), "unverified": (240, 210, 0), "slipped": (230, 30, 30),
}
COUNTED_GRIPS = frozenset({"gripped", "verified"})
"""Grips the robot counts on (the support polygon is drawn through them only)."""
CLOSED_GRIPS = frozenset({"gripped", "slipping", "verified", "unverified", "slipped"})
"""Closed grippers (their feet are dotted in their grip's colour)."""


def load_urdf(urdf_text: str) -> object:
    """Parse URDF text (primitive geometry) into a ``yourdfpy.URDF`` with a scene graph."""
    import yourdfpy  # noqa: PLC0415  (heavy: only the modes that draw a robot pay for it)

    return yourdfpy.URDF.load(io.BytesIO(urdf_text.encode()), build_scene_graph=True,
                              load_meshes=True)


def pose_of(t_world_base: npt.ArrayLike) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """4x4 ``T_world_base`` → (wxyz, position m) for a viser node."""
    t = np.asarray(t_world_base, dtype=np.float64).reshape(4, 4)
    wxyz = np.asarray(vtf.SO3.from_matrix(t[:3, :3]).wxyz, dtype=np.float64)
    return wxyz, t[:3, 3].copy()


class RobotView:
    """Owns ``/robot`` (URDF under the base frame), ``/gravity`` and ``/support/...``.

    ``update(telemetry)`` poses everything from one snapshot in one atomic update; joint
    names in telemetry are matched to the URDF's actuated joints by name.
    """

    def __init__(self, server: viser.ViserServer, urdf_text: str | None) -> None:
        self._server = server
        self._base = server.scene.add_frame("/robot", show_axes=False)
        self._urdf: ViserUrdf | None = None
        self._joint_names: tuple[str, ...] = ()
        if urdf_text:
            self.load_urdf(urdf_text)
        self._feet = server.scene.add_point_cloud(
            "/support/feet", np.zeros((1, 3), np.float32), (0, 0, 0), point_size=0.02,
            precision="float32", point_shape="circle", visible=False,
        )
        self._last_label: tuple[str, tuple[float, ...]] = ("", ())
        self._last_support: object = None

    def load_urdf(self, urdf_text: str) -> None:
        """Draw the robot from its URDF (once; also later, when the server answers after the
        console is up). A bad URDF costs the model, not the console."""
        if self._urdf is not None:
            return
        try:
            # Translucent: the footholds and markers under a leg or gripper stay visible.
            drawn = ViserUrdf(self._server, load_urdf(urdf_text),  # type: ignore[arg-type]
                              root_node_name="/robot", mesh_color_override=ROBOT_RGBA)
        except Exception as exc:
            logger.warning("robot URDF not drawn: %s", exc)
            return
        self._joint_names = drawn.get_actuated_joint_names()
        self._urdf = drawn  # last: the telemetry thread poses it only once it is whole

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The URDF's actuated joints, in ``update_cfg`` order."""
        return self._joint_names

    def update(self, telemetry: protocol.Telemetry) -> None:
        """Pose the robot, gravity arrow, support polygon and margin label from ``telemetry``."""
        by_name = {j.name: j.position_rad for j in telemetry.joints}
        base_pos = np.zeros(3)
        out = np.array([0.0, 0.0, 1.0])
        with self._server.atomic():  # base pose and joints land in the same frame
            if telemetry.T_world_base is not None:
                wxyz, base_pos = pose_of(telemetry.T_world_base)
                out = np.asarray(telemetry.T_world_base, dtype=np.float64)[:3, 2]
                self._base.wxyz = wxyz
                self._base.position = base_pos
            if self._urdf is not None and self._joint_names:
                cfg = np.array([by_name.get(n, 0.0) for n in self._joint_names])
                self._urdf.update_cfg(cfg)
        # Re-adding the overlays every frame floods the client (and starves its GUI
        # updates): redraw them only when what they show has changed.
        key = (
            tuple(np.round(base_pos, 3)),
            tuple((t.limb, t.grip, tuple(np.round(t.foot_world_m, 3)) if t.foot_world_m else None)
                  for t in telemetry.limbs),
            None if telemetry.stability_margin_m is None
            else round(telemetry.stability_margin_m, 3),
        )
        if key != self._last_support:
            self._last_support = key
            self._draw_support(telemetry, base_pos, out)

    def _draw_support(
        self, telemetry: protocol.Telemetry, base_pos: npt.NDArray[np.float64],
        out: npt.NDArray[np.float64],
    ) -> None:
        gripping = [
            limb for limb in telemetry.limbs
            if limb.foot_world_m is not None and limb.grip in CLOSED_GRIPS
        ]
        margin = telemetry.stability_margin_m
        stable = margin is not None and margin > 0.0
        g_dir = GRAVITY_WORLD / np.linalg.norm(GRAVITY_WORLD)
        # Drawn above the body (out of the wall), where it is not hidden by the base.
        start = base_pos + out * 0.12
        arrow = np.stack([start, start + g_dir * 0.15])[None, :, :].astype(np.float32)
        self._server.scene.add_arrows(
            "/gravity", arrow, (40, 40, 200), shaft_radius=0.004, head_radius=0.01,
            head_length=0.025,
        )
        if gripping:
            feet = np.array([limb.foot_world_m for limb in gripping], dtype=np.float64)
            counted = np.array([limb.foot_world_m for limb in gripping
                                if limb.grip in COUNTED_GRIPS], dtype=np.float64).reshape(-1, 3)
            # The hull is taken along gravity (what the margin is measured on) but drawn
            # through the feet themselves, just off the rock, where the eye expects it.
            if len(counted) >= 2:
                hull = counted[support_polygon_order(counted, GRAVITY_WORLD)] + out * 0.01
                self._server.scene.add_line_segments(
                    "/support/polygon", polygon_segments(hull),
                    SUPPORT_RGB if stable else UNSTABLE_RGB, thickness=0.004,
                )
            else:
                self._server.scene.remove_by_name("/support/polygon")
            self._feet.points = feet.astype(np.float32)
            self._feet.colors = np.array(
                [GRIP_RGB.get(limb.grip, (0, 0, 0)) for limb in gripping], dtype=np.uint8
            )
            self._feet.visible = True
        else:
            self._feet.visible = False
        text = "margin: n/a" if margin is None else f"margin {margin * 1000:.0f} mm"
        where = base_pos + out * 0.12
        if (text, tuple(np.round(where, 3))) != self._last_label:
            self._server.scene.add_label("/support/margin", text, position=where)
            self._last_label = (text, tuple(np.round(where, 3)))

"""Sag feed-forward: goals that put a free limb where it was meant to be, not where it sags to.

A position-mode servo with the factory integral gain of 0 is a spring about its goal: holding a
torque ``tau`` it stands ``tau * compliance`` short of it (``joint_compliance_rad_per_nm``). A
limb in the air carries only its own weight, which the robot's own model (link masses and the
gravity direction in the base frame) predicts, so the goal is offset by that deflection:
``goal = q_wanted + compliance * tau_hold(q_wanted)``. Unreduced yaws (48.8 N·m/rad) sag a free
foot by about a centimetre without it. What the model does not know (a cable's pull, a heavier
gripper) stays as a residual that the encoders show and the settling check measures.

Stance limbs are not offset here: their loads are shared through the closed chain, and a goal
offset computed from a predicted split would build internal forces wherever the prediction
misses.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np
from numpy.typing import NDArray

from robot._description import RobotDescription
from robot.kinematics import gravity_torques_for_chain, limb_chain

FloatArray = NDArray[np.float64]

Offset = Callable[[FloatArray], FloatArray]
"""Joint angles (4,) [rad] of one limb -> goal offset (4,) [rad] that cancels its sag."""


def free_limb_sag_offset(
    description: RobotDescription,
    limb: str,
    compliance_rad_per_nm: Mapping[str, float],
    gravity_base: FloatArray,
) -> Offset:
    """The goal offset of ``limb`` hanging free with gravity ``gravity_base`` [m/s², B].

    ``tau_hold`` is the torque the motors apply to hold the limb still
    (:func:`robot.kinematics.gravity_torques_for_chain`); a servo at its goal minus
    ``compliance * tau_hold`` gives exactly that, so offsetting the goal by it lands the joint
    on the wanted angle.
    """
    spec = description.limb(limb)
    compliance = np.array([compliance_rad_per_nm[name] for name in spec.joint_names])
    gravity = np.asarray(gravity_base, dtype=float).reshape(3).copy()

    def offset(q: FloatArray) -> FloatArray:
        chain = limb_chain(spec, np.asarray(q, dtype=float))
        tau_hold = np.asarray(gravity_torques_for_chain(spec, chain, gravity))
        return compliance * tau_hold

    return offset

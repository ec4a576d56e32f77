"""The pull test primitive against a foot held by a spring of rock, or by nothing: its verdict
comes from the measured joint torques and the foot's kinematics, tick by tick."""

from __future__ import annotations

import numpy as np
import pytest

from robot.control._primitives import ServoReading
from robot.control._pull_test import PullTestPrimitive, PullTestSettings
from robot.kinematics import foot_torques_for_chain, limb_chain, limb_forward, limb_inverse

OTHERS = ("limb_1", "limb_2", "limb_3")


class _Foot:
    """limb_0 on the wall: compliant servos (``servo_m_per_n`` of foot give per newton) and a
    grip of stiffness ``grip_n_m`` that lets go above ``breaks_at_n``; None holds nothing."""

    def __init__(self, description, grip_n_m: float | None, *, breaks_at_n: float = np.inf,
                 servo_m_per_n: float = 5e-5) -> None:
        self.limb = description.limb("limb_0")
        self.q0 = self.limb.nominal_stance.as_array()
        self.foot0 = limb_forward(self.limb, self.q0).foot_in_base
        self.normal = limb_chain(self.limb, self.q0).palm_normal_in_base
        self.grip_n_m = grip_n_m
        self.breaks_at_n = breaks_at_n
        self.servo_m_per_n = servo_m_per_n
        self.tau0 = np.array([0.4, -1.5, -1.5, 0.6])
        self.others = {n: description.limb(n) for n in OTHERS}
        self.q = self.q0.copy()
        self.force_n = 0.0

    def solve(self, foot_base, normal_base):
        return limb_inverse(self.limb, foot_base, normal_base)

    def readings(self, goals: dict[str, float], stamp_s: float) -> dict[str, ServoReading]:
        names = self.limb.joint_names
        q_goal = np.array([goals.get(n, q) for n, q in zip(names, self.q0, strict=True)])
        goal_foot = limb_forward(self.limb, q_goal).foot_in_base
        pull = goal_foot - self.foot0
        if self.grip_n_m is None:
            foot, force = goal_foot, np.zeros(3)
        else:  # the goal's displacement splits between the servos' give and the grip's spring
            k = 1.0 / (1.0 / self.grip_n_m + self.servo_m_per_n)
            force = k * pull
            if np.linalg.norm(force) > self.breaks_at_n:
                self.grip_n_m = None
                foot, force = goal_foot, np.zeros(3)
            else:
                foot = self.foot0 + force / self.grip_n_m
        self.q = limb_inverse(self.limb, foot, self.normal)
        self.force_n = float(np.linalg.norm(force))
        tau = self.tau0 + foot_torques_for_chain(limb_chain(self.limb, self.q), force)
        out = {n: ServoReading(float(q), 0.0, float(t), stamp_s)
               for n, q, t in zip(names, self.q, tau, strict=True)}
        for name, limb in self.others.items():
            for joint, q in zip(limb.joint_names, limb.nominal_stance.as_array(), strict=True):
                out[joint] = ServoReading(float(q), 0.0, 0.0, stamp_s)
        return out

    def feet_base(self, measured):
        feet = {}
        for name, limb in [("limb_0", self.limb), *self.others.items()]:
            q = np.array([measured[j].position_rad for j in limb.joint_names])
            feet[name] = limb_forward(limb, q).foot_in_base
        return feet

    def push_map(self, q):
        chain = limb_chain(self.limb, q)
        return np.column_stack([foot_torques_for_chain(chain, e) for e in np.eye(3)])


def _run(foot: _Foot, *, stale_after_s: float | None = None, settings=None,
         garbled_at_s: float | None = None, goal_start=None):
    test = PullTestPrimitive(
        "limb_0", foot.limb.joint_names, solve=foot.solve, feet_base=foot.feet_base,
        push_map=foot.push_map, reference=OTHERS, foot_base=foot.foot0,
        normal_base=foot.normal, start_s=0.0, settings=settings, goal_start=goal_start,
    )
    goals: dict[str, float] = {}
    if goal_start is not None:
        goals.update(zip(foot.limb.joint_names, goal_start.tolist(), strict=True))
    t, peak = 0.0, 0.0
    while not test.finished and t < 20.0:
        stamp = t if stale_after_s is None else min(t, stale_after_s)
        readings = foot.readings(goals, stamp)
        if garbled_at_s is not None and abs(t - garbled_at_s) < 0.0025:  # one bad reply
            readings = {n: ServoReading(r.position_rad + 0.3, r.current_a, -r.torque_nm,
                                        r.stamp_s) for n, r in readings.items()}
        goals.update(test.step(t, readings))
        peak = max(peak, foot.force_n)
        t += 0.005
    return test, peak, goals


def test_a_holding_grip_passes_with_the_load_it_showed(description):
    foot = _Foot(description, grip_n_m=20000.0)
    test, peak, goals = _run(foot)
    assert test.result is not None and test.result[0], test.detail
    assert test.force_n >= 5.0 and test.moved_m < 0.002
    assert peak < 30.0  # it stops loading once the target is shown
    q = np.array([goals[j] for j in foot.limb.joint_names])
    assert np.allclose(q, foot.q0, atol=1e-9)  # unloaded: back to the start


@pytest.mark.parametrize("at_s", [0.25, 0.40, 0.55])
def test_one_garbled_reading_decides_nothing(description, at_s):
    foot = _Foot(description, grip_n_m=20000.0)
    test, _, _ = _run(foot, garbled_at_s=at_s)
    assert test.result is not None and test.result[0], test.detail


def test_a_grip_on_nothing_fails_as_no_hold(description):
    foot = _Foot(description, grip_n_m=None)
    test, _, _ = _run(foot)
    assert test.result is not None and not test.result[0]
    reason = test.result[1]
    assert "no hold" in reason and "foot moved 12.0 mm" in reason and "load 0.0 N" in reason


def test_a_grip_that_breaks_under_the_pull_fails(description):
    foot = _Foot(description, grip_n_m=20000.0, breaks_at_n=10.0)
    settings = PullTestSettings(target_force_n=15.0, max_displacement_m=0.006, steps=8)
    test, _, _ = _run(foot, settings=settings)
    assert test.result is not None and not test.result[0]
    assert "let go" in test.result[1] or "slid" in test.result[1] or "no hold" in test.result[1]


def test_stale_readings_give_no_verdict_and_the_foot_is_unloaded(description):
    foot = _Foot(description, grip_n_m=None)
    test, _, goals = _run(foot, stale_after_s=0.2)
    assert test.result is None and "no fresh servo readings" in test.detail
    q = np.array([goals[j] for j in foot.limb.joint_names])
    assert np.allclose(q, foot.q0, atol=1e-9)


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="target_force_n"):
        PullTestSettings(target_force_n=0.0)
    with pytest.raises(ValueError, match="steps"):
        PullTestSettings(steps=0)


class _TurningBase(_Foot):
    """As :class:`_Foot`, and the base turns on its compliant stance under the pull
    (``turn_rad_per_n`` about the wall normal through the base origin), so every foot, held
    where it is in the world, is read at another place in the base frame."""

    def __init__(self, description, *, turn_rad_per_n: float, **kwargs) -> None:
        super().__init__(description, **kwargs)
        self.turn_rad_per_n = turn_rad_per_n
        self.other_normals = {
            name: limb_chain(limb, limb.nominal_stance.as_array()).palm_normal_in_base
            for name, limb in self.others.items()
        }

    def readings(self, goals, stamp_s):
        out = super().readings(goals, stamp_s)
        angle = self.turn_rad_per_n * self.force_n
        c, s = np.cos(angle), np.sin(angle)
        R_T = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # world -> turned base
        foot = limb_forward(self.limb, self.q).foot_in_base
        q = limb_inverse(self.limb, R_T @ foot, R_T @ self.normal)
        for name, value in zip(self.limb.joint_names, q, strict=True):
            out[name] = ServoReading(float(value), 0.0, out[name].torque_nm, stamp_s)
        for name, limb in self.others.items():
            nominal = limb_forward(limb, limb.nominal_stance.as_array()).foot_in_base
            q = limb_inverse(limb, R_T @ nominal, R_T @ self.other_normals[name])
            for joint, value in zip(limb.joint_names, q, strict=True):
                out[joint] = ServoReading(float(value), 0.0, 0.0, stamp_s)
        return out


def test_a_base_that_turns_under_the_pull_is_not_a_slide(description):
    """~20 mrad of turn at the test's load moves the foot 6 mm against the other feet's mean;
    fitted rigidly onto the other feet it has not moved, and the grip passes."""
    foot = _TurningBase(description, grip_n_m=20000.0, turn_rad_per_n=3e-3)
    test, _, _ = _run(foot)
    assert test.result is not None and test.result[0], test.detail
    assert test.moved_m < 0.002


def test_goals_that_stood_off_the_angles_are_kept_and_returned_to(description):
    """A free limb's goals carry its sag feed-forward: the test pulls from those goals and
    hands them back, instead of dropping the offset (which lets the foot give before the
    pull began) and ending on the bare measured angles."""
    foot = _Foot(description, grip_n_m=20000.0)
    held = foot.q0 + np.array([0.004, -0.001, 0.001, 0.0])
    test, _, goals = _run(foot, goal_start=held)
    assert test.result is not None and test.result[0], test.detail
    q = np.array([goals[j] for j in foot.limb.joint_names])
    assert np.allclose(q, held, atol=1e-9)

"""Slip and fall detection: a verified limb whose joints unload or whose foot drifts, and a
base whose estimate jumps; loads that change on purpose are exempt."""

from __future__ import annotations

import numpy as np

from robot.control._slip import SlipDetector, SlipSettings

ORIGIN = np.zeros(3)
LOADS = {"limb_0": 2.0, "limb_1": 2.5, "limb_2": 2.5, "limb_3": 2.0}


def _feed(detector, t0, t1, loads, *, drift=None, origin=ORIGIN, exempt=(), dt=0.005):
    slips = []
    t = t0
    while t < t1:
        slips += detector.update(t, loads, drift or {}, origin, exempt)
        t += dt
    return slips, t


def test_a_limb_whose_joints_unload_has_slipped():
    detector = SlipDetector()
    slips, t = _feed(detector, 0.0, 0.5, LOADS)
    assert slips == []
    slips, _ = _feed(detector, t, t + 0.05, {**LOADS, "limb_2": 0.3})
    assert [s.limb for s in slips] == ["limb_2"]
    assert slips[0].load_nm == 0.3 and slips[0].peak_nm == 2.5


def test_a_slow_change_of_load_or_one_noisy_reading_is_not_a_slip():
    detector = SlipDetector()
    t = 0.0
    slips = []
    for k in range(400):  # loads drift by half over 2 s (a base move shares them anew)
        scale = 1.0 - 0.5 * k / 400
        slips += detector.update(t, {n: v * scale for n, v in LOADS.items()}, {}, ORIGIN)
        t += 0.005
    slips += detector.update(t, {**LOADS, "limb_0": 0.0}, {}, ORIGIN)  # one bad reading
    slips += detector.update(t + 0.005, LOADS, {}, ORIGIN)
    assert slips == []


def test_exempt_limbs_and_small_loads_are_left_alone():
    detector = SlipDetector()
    _, t = _feed(detector, 0.0, 0.5, LOADS)
    slips, t = _feed(detector, t, t + 0.1, {**LOADS, "limb_1": 0.1}, exempt=("limb_1",))
    assert slips == []
    light = SlipDetector(SlipSettings(min_unload_nm=0.8))
    _, t = _feed(light, 0.0, 0.5, {"limb_0": 0.6})
    slips, _ = _feed(light, t, t + 0.1, {"limb_0": 0.0})
    assert slips == []  # 0.6 N·m is within the noise of a limb's own weight


def test_a_drifting_foot_and_a_jumping_base_are_reported():
    detector = SlipDetector()
    _, t = _feed(detector, 0.0, 0.3, LOADS)
    slips, t = _feed(detector, t, t + 0.05, LOADS, drift={"limb_3": 0.014})
    assert [s.limb for s in slips] == ["limb_3"] and slips[0].drift_m == 0.014
    slips, _ = _feed(detector, t, t + 0.05, LOADS, origin=np.array([0.0, 0.0, -0.03]))
    assert any(s.limb is None and s.jump_m > 0.02 for s in slips)


def test_one_garbled_base_reading_is_not_a_fall():
    detector = SlipDetector()
    _, t = _feed(detector, 0.0, 0.3, LOADS)
    slips = detector.update(t, LOADS, {}, np.array([0.0, 0.234, 0.0]))  # one bad tick
    slips += _feed(detector, t + 0.005, t + 0.2, LOADS)[0]
    assert slips == []

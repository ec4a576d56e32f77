"""The pull test: load a new grip step by step and watch what the hardware measures.

A closed gripper that bit may still hold nothing (poor rock, a flake, spines on a bare edge):
the current rise only says the spines met something. The pull test asks the grip to carry a
little: the limb's foot goal moves out along a pull direction (out of the rock, along the palm
normal) in ``steps`` increments up to ``max_displacement_m`` (2 mm steps to 12 mm), each held
for ``step_s``. A grip that holds keeps the foot where it is, so the position error of the
limb's servos builds a force on the rock that the joints' measured torques show (``J^T f``,
estimated back to a foot force by least squares); a grip that holds nothing lets the foot
follow its goal with no load.

- **passed**: the estimated pull force reached ``target_force_n`` and the foot, measured by
  forward kinematics against the other closed feet fitted rigidly (so a base that gives or
  turns a little does not count), moved no more than its goal did;
- **failed**: the foot followed its goal to ``max_displacement_m`` while the load stayed under
  the target ("foot moved 12.0 mm, load rose 0.4 N of 5 N"), or the load fell away during the
  test (the grip let go under it).

Either way the goal then returns to where it started (phase ``unloading``) and the primitive
ends. The load is small (5 N against the 150 N a good grip holds) and lasts about a second,
so the other grips carry the reaction within their margins. Pure code: the clock and the
servo readings in, goals out.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from robot.control._primitives import Primitive, ServoReading
from robot.kinematics import rigid_fit

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


_SAMPLES = 3
"""Fresh readings a load step is judged on (their median)."""
_IMPLAUSIBLE_FACTOR = 5.0
"""A foot 'moved' this many times the test's reach is a reading error, not a slide."""


@dataclass(frozen=True)
class PullOutcome:
    """A finished pull test: ``serial`` grows per test, so each verdict is applied once."""

    serial: int
    passed: bool
    reason: str


@dataclass(frozen=True)
class PullTestSettings:
    """How hard and how far a pull test pulls.

    ``target_force_n`` [N]: the load a grip must show to pass; ``max_displacement_m`` [m]: how
    far the foot goal moves at most; ``steps`` load steps of ``step_s`` [s] each after a
    ``baseline_s`` [s] of averaging; ``unload_s`` [s] back to the start; ``slide_margin_m`` [m]:
    how far the measured foot may move beyond its goal's displacement before it counts as
    sliding; ``let_go_fraction``: a load that falls below this share of its peak mid-test means
    the grip let go.
    """

    target_force_n: float = 5.0
    max_displacement_m: float = 0.012
    steps: int = 6
    step_s: float = 0.15
    baseline_s: float = 0.1
    unload_s: float = 0.25
    slide_margin_m: float = 0.003
    let_go_fraction: float = 0.4

    def __post_init__(self) -> None:
        for name in ("target_force_n", "max_displacement_m", "step_s", "baseline_s", "unload_s",
                     "slide_margin_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if self.steps < 1:
            raise ValueError(f"steps must be >= 1, got {self.steps}")
        if not 0.0 < self.let_go_fraction < 1.0:
            raise ValueError(f"let_go_fraction must be in (0, 1), got {self.let_go_fraction}")

    @property
    def duration_s(self) -> float:
        """Longest run of one test [s]."""
        return self.baseline_s + self.steps * self.step_s + self.unload_s


def _newtons(value: float) -> str:
    """A force to 0.1 N, without a "-0.0"."""
    return f"{round(value, 1) + 0.0:.1f}"


class PullTestPrimitive(Primitive):
    """Runs one pull test on ``limb`` (see the module docstring).

    ``solve(foot_base, normal_base) -> q`` is the limb's IK; ``feet_base(measured)`` gives every
    limb's FK foot [m, B] from the readings; ``push_map(q) -> (4, 3)`` the limb's joint torques
    [N·m] per newton the foot pushes on the rock (B); ``reference`` the other closed limbs the
    foot is measured against. ``result`` is ``(passed, reason)`` once finished.
    """

    name = "pull_test"

    def __init__(
        self,
        limb: str,
        joints: Sequence[str],
        *,
        solve: Callable[[FloatArray, FloatArray], FloatArray],
        feet_base: Callable[[Mapping[str, ServoReading]], Mapping[str, FloatArray]],
        push_map: Callable[[FloatArray], FloatArray],
        own_weight: Callable[[FloatArray], FloatArray] | None = None,
        reference: Sequence[str],
        foot_base: FloatArray,
        normal_base: FloatArray,
        start_s: float,
        settings: PullTestSettings | None = None,
        goal_start: FloatArray | None = None,
    ) -> None:
        super().__init__(limb, joints, start_s)
        self.goal_start = None if goal_start is None else np.asarray(goal_start, dtype=float)
        """The limb's goals [rad] when the test starts (None: its measured angles). The test
        moves them by the IK's change only and returns them there, so a goal that stood off
        the measured angles (a sag feed-forward, a load's deflection) is kept: dropping it
        would let the foot give by that much before the pull even began."""
        self._goal_offset = np.zeros(len(self.servos))
        if not reference:
            raise ValueError("a pull test needs other closed feet to measure the foot against")
        self.settings = settings or PullTestSettings()
        self._solve = solve
        self._feet_base = feet_base
        self._push_map = push_map
        self._own_weight = own_weight
        self.reference = tuple(reference)
        self.foot_start_base = np.asarray(foot_base, dtype=float).copy()
        normal = np.asarray(normal_base, dtype=float)
        self.direction_base = normal / float(np.linalg.norm(normal))
        self.normal_base = self.direction_base.copy()
        self.result: tuple[bool, str] | None = None
        self.detail = "baseline"
        self.force_n = 0.0
        self.peak_force_n = 0.0
        self.moved_m = 0.0
        self.commanded_m = 0.0
        self._q0: FloatArray | None = None
        self._q_goal: FloatArray | None = None
        self._q_step_start: FloatArray | None = None
        self._baseline: list[FloatArray] = []
        self._tau0: FloatArray | None = None
        self._foot0: FloatArray | None = None
        self._refs0: FloatArray | None = None
        self._step = 0
        self._step_issued_s = start_s
        self._samples: list[tuple[float, float]] = []
        self._last_stamp = -math.inf
        self._unload_from_s: float | None = None
        self._unload_q: FloatArray | None = None

    # ---- measurements -------------------------------------------------------------------
    def _feet(self, measured: Mapping[str, ServoReading]) -> tuple[FloatArray, FloatArray]:
        """The limb's foot (3,) and the reference feet (R, 3) [m, B], from the readings."""
        feet = self._feet_base(measured)
        assert self.limb is not None
        return (np.asarray(feet[self.limb], dtype=float),
                np.array([feet[name] for name in self.reference], dtype=float))

    def _foot_moved_m(self, measured: Mapping[str, ServoReading]) -> float:
        """How far [m] the foot moved against the reference feet since the baseline.

        The reference feet are fitted rigidly (rotation and translation) onto where they were,
        so a base that turns a little on its compliant stance under the pull (a few mrad turn
        a foot 0.25 m away by millimetres) does not read as a slide; with two reference feet
        only the translation is fitted (``rigid_fit`` keeps the rotation).
        """
        assert self._foot0 is not None and self._refs0 is not None
        foot, refs = self._feet(measured)
        back = rigid_fit(refs, self._refs0)  # this reading's base frame -> the baseline's
        return float(np.linalg.norm(back[:3, :3] @ foot + back[:3, 3] - self._foot0))

    def _torques(self, measured: Mapping[str, ServoReading]) -> FloatArray:
        return np.array([measured[j].torque_nm for j in self.servos])

    def _pull_force(self, measured: Mapping[str, ServoReading]) -> float:
        """The foot's push on the rock along the pull direction [N], from the torque change."""
        assert self._tau0 is not None and self._q0 is not None
        q = np.array([measured[j].position_rad for j in self.servos])
        push_map = self._push_map(q)
        change = self._torques(measured) - self._tau0
        if self._own_weight is not None:  # the limb's own weight acts differently as it moves
            change = change - (self._own_weight(q) - self._own_weight(self._q0))
        force, *_ = np.linalg.lstsq(push_map, change, rcond=None)
        return float(force @ self.direction_base)

    # ---- the primitive --------------------------------------------------------------------
    def step(self, now_s: float, measured: Mapping[str, ServoReading]) -> dict[str, float]:
        """Goals for the limb. Each phase is judged on readings the bus took long enough after
        its goal went out (their ``stamp_s``), so a slow or stalled bus delays the test instead
        of judging stale readings; one that stays silent ends it without a verdict."""
        cfg = self.settings
        stamp = min(measured[j].stamp_s for j in self.servos) or now_s
        if self._q0 is None:
            self._q0 = np.array([measured[j].position_rad for j in self.servos])
            self._q_goal = self._q0.copy() if self.goal_start is None else self.goal_start.copy()
            if self.goal_start is not None:
                try:
                    rigid = np.asarray(self._solve(self.foot_start_base, self.normal_base))
                    self._goal_offset = self.goal_start - rigid
                except Exception:  # noqa: BLE001 - _next_step reports an unreachable goal
                    self._goal_offset = self.goal_start - self._q0
        assert self._q_goal is not None
        if self._unload_from_s is not None:
            return self._unload(now_s)
        if now_s - self.start_s > 4.0 * cfg.duration_s + 2.0:
            self.abort("no fresh servo readings to judge it by", now_s)
            return self._unload(now_s)
        if self._tau0 is None:
            self.phase = "baseline"
            if stamp > self.start_s:
                self._baseline.append(self._torques(measured))
            if stamp >= self.start_s + cfg.baseline_s and self._baseline:
                self._tau0 = np.mean(self._baseline, axis=0)
                self._foot0, self._refs0 = self._feet(measured)
                return self._next_step(now_s)
            return self._goals(self._q_goal)
        self.phase = "loading"
        if stamp < self._step_issued_s + cfg.step_s or stamp <= self._last_stamp:
            return self._goals(self._q_goal)
        self._last_stamp = stamp
        moved = self._foot_moved_m(measured)
        if moved > _IMPLAUSIBLE_FACTOR * cfg.max_displacement_m:
            return self._goals(self._q_goal)  # a reading no foot can give: not evidence
        self._samples.append((self._pull_force(measured), moved))
        if len(self._samples) < _SAMPLES:
            return self._goals(self._q_goal)
        # the median of a few fresh readings: one garbled reply decides nothing
        self.force_n = float(np.median([f for f, _ in self._samples]))
        self.moved_m = float(np.median([m for _, m in self._samples]))
        self.peak_force_n = max(self.peak_force_n, self.force_n)
        self.detail = (
            f"step {self._step}/{cfg.steps}: goal {1000 * self.commanded_m:.1f} mm, "
            f"foot {1000 * self.moved_m:.1f} mm, load {_newtons(self.force_n)} N "
            f"of {cfg.target_force_n:.0f} N"
        )
        verdict = self._judge(final=self._step >= cfg.steps)
        if verdict is not None:
            return self._finish(verdict, now_s)
        return self._next_step(now_s)

    def _next_step(self, now_s: float) -> dict[str, float]:
        """Move the foot goal one step further out and note when it went."""
        cfg = self.settings
        self._step += 1
        self._step_issued_s = now_s
        self._samples = []
        self.phase = "loading"
        self.commanded_m = cfg.max_displacement_m * self._step / cfg.steps
        target = self.foot_start_base + self.commanded_m * self.direction_base
        try:
            self._q_goal = (np.asarray(self._solve(target, self.normal_base), dtype=float)
                            + self._goal_offset)
        except Exception as exc:  # noqa: BLE001 - any IK failure ends the test, unloaded
            return self._finish((False, f"the pull goal is out of reach: {exc}"), now_s)
        return self._goals(self._q_goal)

    def _judge(self, *, final: bool) -> tuple[bool, str] | None:
        cfg = self.settings
        words = (f"foot moved {1000 * self.moved_m:.1f} mm for a goal of "
                 f"{1000 * self.commanded_m:.1f} mm, load {_newtons(self.force_n)} N")
        if self.moved_m > self.commanded_m + cfg.slide_margin_m:
            return False, f"the foot slid: {words}"
        if self.force_n >= cfg.target_force_n:
            return True, f"{words} (at least {cfg.target_force_n:.0f} N)"
        if (self.peak_force_n >= 0.5 * cfg.target_force_n
                and self.force_n < cfg.let_go_fraction * self.peak_force_n):
            return False, f"the grip let go under load: {words} after {self.peak_force_n:.1f} N"
        if final:
            return False, (f"no hold: {words}, under the {cfg.target_force_n:.0f} N a holding "
                           "grip shows")
        return None

    def abort(self, reason: str, now_s: float) -> None:
        """Stop loading (a freeze): no verdict, the foot goal returns to where it started."""
        if self._unload_from_s is not None or self.finished:
            return
        self.detail = f"stopped: {reason}"
        if self._q_goal is None:
            self.finished = True
            return
        self._unload_from_s = now_s
        self._unload_q = self._q_goal

    def _finish(self, verdict: tuple[bool, str], now_s: float) -> dict[str, float]:
        self.result = verdict
        self.detail = ("passed: " if verdict[0] else "failed: ") + verdict[1]
        logger.info("pull test %s %s", self.limb, self.detail)
        self._unload_from_s = now_s
        self._unload_q = self._q_goal
        return self._unload(now_s)

    def _unload(self, now_s: float) -> dict[str, float]:
        assert self._unload_from_s is not None and self._q0 is not None
        assert self._unload_q is not None
        self.phase = "unloading"
        fraction = min(max((now_s - self._unload_from_s) / self.settings.unload_s, 0.0), 1.0)
        home = self._q0 if self.goal_start is None else self.goal_start
        q = self._unload_q + fraction * (home - self._unload_q)
        if fraction >= 1.0:
            self.finished = True
        return self._goals(q)

    def _goals(self, q: FloatArray) -> dict[str, float]:
        return dict(zip(self.servos, q.tolist(), strict=True))

    def progress(self, now_s: float) -> float:
        if self.finished:
            return 1.0
        return min(max((now_s - self.start_s) / self.settings.duration_s, 0.0), 0.999)

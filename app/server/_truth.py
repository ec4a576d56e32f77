"""The simulated world's truth on a channel of its own (simulation only).

At a low rate (10 Hz by default) the publisher reads the world behind the emulated chain (grips
with their capacity and load, foot forces, slips, falls, supply power, simulated-time lag) and
sends it as :class:`app.protocol.SimTruth` to every ``/ws`` client and to the recording
(``/sim/truth``). Nothing here flows back: the robot's control never sees it, so tests, the
recording and the console can compare what the robot believes with what is true.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
from typing import Any

import numpy as np

from app import protocol

__all__ = ["TruthPublisher", "sim_truth"]

logger = logging.getLogger(__name__)

TRUTH_RATE_HZ = 10.0


def _vec(v: Any) -> tuple[float, float, float]:
    a = np.asarray(v, dtype=float).reshape(3)
    return (float(a[0]), float(a[1]), float(a[2]))


def sim_truth(world: Any, chain: Any, *, seq: int, time_s: float,
              events: tuple[str, ...] = ()) -> protocol.SimTruth:
    """One :class:`~app.protocol.SimTruth` from a ``robot.sim.ClimbingModel`` and its
    ``EmulatedChain``."""
    states = world.grip_states()
    feet = world.foot_positions_world()
    forces = world.foot_forces_world()
    moments = world.foot_moments_world()
    capacities = world.grip_capacities()
    grips = []
    for limb in sorted(states):
        force = forces.get(limb)
        capacity = capacities.get(limb)
        grips.append(protocol.SimGripTruth(
            limb=limb, state=states[limb], foot_world_m=_vec(feet[limb]),
            force_world_n=None if force is None else _vec(force),
            moment_world_nm=None if limb not in moments else _vec(moments[limb]),
            load_n=None if force is None else float(np.linalg.norm(force)),
            capacity_n=None if capacity is None else float(capacity.force_n),
            capacity_nm=None if capacity is None else float(capacity.moment_nm),
            score=None if capacity is None or capacity.score is None else float(capacity.score),
            hold=None if capacity is None else capacity.kind,
        ))
    T = np.asarray(world.base_pose_world(), dtype=float)
    stats = chain.physics_stats()
    return protocol.SimTruth(
        seq=seq, time_s=time_s, sim_time_s=float(stats["sim_time_s"]),
        sim_lag_s=float(stats["lag_s"]), sim_dropped_s=float(stats["dropped_s"]),
        fallen=bool(world.fallen),
        T_world_base=tuple((float(r[0]), float(r[1]), float(r[2]), float(r[3])) for r in T),
        grips=tuple(grips), supply_power_w=float(chain.supply_power_w()),
        joint_torques_nm={k: float(v) for k, v in world.joint_torques().items()},
        events=events,
    )


class TruthPublisher:
    """Sends the world's truth to the hub's clients and recorder at ``rate_hz``.

    ``hub`` is the :class:`~app.server._hub.ServerHub`, ``world`` and ``chain`` the simulated
    robot's ``ClimbingModel`` and ``EmulatedChain``.
    """

    def __init__(self, hub: Any, world: Any, chain: Any, *,
                 rate_hz: float = TRUTH_RATE_HZ) -> None:
        if not 0.0 < rate_hz <= 50.0:
            raise ValueError(f"truth rate must be in (0, 50] Hz, got {rate_hz}")
        self.hub = hub
        self.world = world
        self.chain = chain
        self.period_s = 1.0 / rate_hz
        self.sent = 0
        self._seen_events = 0
        self._task: asyncio.Task[None] | None = None

    def start(self) -> None:
        """Start publishing (on the running event loop)."""
        self._task = asyncio.get_running_loop().create_task(self._run(), name="sim-truth")

    async def stop(self) -> None:
        """Stop publishing."""
        if self._task is not None:
            self._task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._task
            self._task = None

    def message(self) -> protocol.SimTruth:
        """The truth now (the events since the previous message)."""
        events, self._seen_events = self.world.events_since(self._seen_events)
        return sim_truth(self.world, self.chain, seq=self.sent,
                         time_s=self.hub.uptime_s(), events=tuple(events))

    async def _run(self) -> None:
        failing = ""
        next_at = time.monotonic()
        while True:
            next_at += self.period_s
            await asyncio.sleep(max(0.0, next_at - time.monotonic()))
            next_at = max(next_at, time.monotonic() - self.period_s)  # no bursts after a stall
            try:
                text = protocol.encode(self.message())
                self.sent += 1
                for client in list(self.hub.clients.values()):
                    client.send_telemetry(text)
                if self.hub.recorder is not None:
                    self.hub.recorder.log("/sim/truth", text)
            except Exception as exc:  # never let one bad frame end the channel
                if repr(exc) != failing:
                    logger.exception("sim truth publishing failed")
                    failing = repr(exc)
                continue
            failing = ""

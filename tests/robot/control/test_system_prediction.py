"""The control's torque prediction (the torque-aware split of robot.statics) against what the
servos of the simulated world then measure, through the real bus on the emulated chain.

Stated tolerance: standing on four verified grips on the 60° wall, every joint's predicted
torque is within 12 % of that joint's stall torque of the torque its servo measures (a current
the world's compliant closed chain sets). Measured: worst 8.7-9.6 % (the wrists, ~1.2 N·m the
compliant chain's palm stiffness puts on them that the split does not), median well under 3 %;
the old least-norm split misses by more."""

from __future__ import annotations

import numpy as np
import pytest

from robot.statics import solve_stance

pytestmark = pytest.mark.slow

TOLERANCE_OF_STALL = 0.12


def test_predicted_joint_torques_match_the_measured_ones_on_four_grips(sim, description):
    state = sim.state()
    assert state.gripping == ("limb_0", "limb_1", "limb_2", "limb_3")
    q = {limb.name: np.array([state.joints[j].position_rad for j in limb.joint_names])
         for limb in description.limbs}
    T = np.asarray(state.T_world_base)
    predicted = sim.predictor.torques_nm(T, q, list(state.gripping))
    samples = []
    for _ in range(20):  # average the measured currents over a few snapshots
        samples.append({n: sim.state().joints[n].torque_nm for n in predicted})
        sim.wait_for(sim.state().sequence, 2.0)
    measured = {n: float(np.mean([s[n] for s in samples])) for n in predicted}
    errors = {n: abs(predicted[n] - measured[n]) / description.stall_torque_joint_nm(n)
              for n in predicted}
    worst = max(errors, key=errors.__getitem__)
    assert errors[worst] <= TOLERANCE_OF_STALL, (
        f"{worst}: predicted {predicted[worst]:.2f} N·m, measured {measured[worst]:.2f} N·m "
        f"({100 * errors[worst]:.1f} % of stall)"
    )
    # the old least-norm split would not meet the same tolerance
    feet = sim.predictor.feet_world(T, q, state.gripping)
    least = solve_stance(description, T, feet, sim.predictor.gravity_world,
                         joint_positions=q).joint_torques
    old = max(abs(least[n] - measured[n]) / description.stall_torque_joint_nm(n)
              for n in predicted)
    assert old > errors[worst]

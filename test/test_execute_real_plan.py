"""Issue #6: a real plan (experience accumulation on case1, returned by /plan) executed by MPC + WBC in the sim.

The plan (test/data/plans/case1_real: plan.json + trajectory.npz, 23 modes, 22 transitions, 11 s) fell at
t = 3.2 s while the controller's friction pyramids were 0.3, below the TO's 0.354: the plan's forces were out
of the MPC's and WBC's reach. With ControllerParameters.max_reference_friction 0.45 (not the default, see
there) the controller widens its pyramids to the reference's own use plus 0.05 (0.404 here;
LocomotionController.execute), and the first 6 s (11 transitions) track to a few mm. The rest does not yet:
at t ~ 5.1 s (plan time) the RL foot slides off the cross bar 17 (it sits ~5 mm off the axis, where the
contact normal tilts ~11 degrees, and the WBC asks for ~0.5 f_z of tangential force about the vertical), its
next swing starts below the bar top and snags, and the robot falls at ~8.6-9 s. So the test runs the first
6 s and checks no fall and issue #6's numbers there.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rebar_planner.core.control.controller import ControllerParameters, LocomotionController, friction_demand
from rebar_planner.core.control.reference import Reference
from rebar_planner.core.plan_check import read_plan
from test.support.lockstep_plan import run_plan_in_process

PLAN_DIR = Path(__file__).resolve().parent / "data" / "plans" / "case1_real"
HOLD_S = 0.5
TRACKED_S = 6.0  # of the plan: 11 transitions; past it a stance foot slides off its bar (see above)
MAX_SAG_M = 0.03  # no fall: the base never sinks this far below its lowest planned height
# Measured in process with pyramids of 0.36 to 0.45: base RMS 5.5-6.0 mm, max 17-19 mm, landings at most 6.5 mm
# off their bar axis (through the nodes at 0.45: 6.7 mm, 25 mm, 7.0 mm). Asserted with a margin.
MAX_BASE_RMS_M = 0.01
MAX_BASE_ERROR_M = 0.03
MAX_LANDING_LATERAL_M = 0.008
WIDENING = ControllerParameters(max_reference_friction=0.45)


@pytest.fixture(scope="module")
def written_plan():
    return read_plan(PLAN_DIR)


def test_plan_data_is_the_real_case1_plan(written_plan):
    plan = written_plan.trajectory
    assert not written_plan.mode_errors
    assert len(written_plan.modes) == 23 and len(plan.segment_starts) == 22
    assert plan.duration_s == pytest.approx(11.0)
    # Its forces use more than the old controller pyramid (0.3) but stay in the TO's (0.354).
    fz = plan.contact_forces[..., 2]
    loaded = fz > 1.0
    ratio = np.abs(plan.contact_forces[..., :2]).max(axis=-1)[loaded] / fz[loaded]
    assert 0.3 < ratio.max() <= 0.354 + 1e-3
    assert friction_demand(plan.contact_forces) == pytest.approx(ratio.max())


@pytest.mark.slow
def test_real_plan_in_process_tracks_its_first_11_transitions(robot, case1_grid, written_plan):
    plan = written_plan.trajectory
    record, _, report = run_plan_in_process(robot, case1_grid, plan, HOLD_S, run_s=HOLD_S + TRACKED_S,
                                            params=WIDENING)
    assert record["base_position"][:, 2].min() > plan.base_pose[:, 2].min() - MAX_SAG_M
    assert len(report.landings) == 11
    for landing in report.landings:
        assert landing.lateral_error_m < MAX_LANDING_LATERAL_M, landing
    assert report.base_position_rms_m < MAX_BASE_RMS_M, report
    assert report.base_position_max_m < MAX_BASE_ERROR_M, report


def test_execute_widens_the_friction_pyramids_to_the_reference_and_stand_restores_them(robot, written_plan):
    plan = written_plan.trajectory
    assert LocomotionController(robot).p.max_reference_friction == LocomotionController(robot).wbc.p.friction
    controller = LocomotionController(robot, WIDENING)
    base = controller.wbc.p.friction
    controller.execute(Reference(plan, robot), 0.0)
    demand = friction_demand(plan.contact_forces)
    assert demand > base
    widened = demand + controller.p.reference_friction_headroom
    assert controller.wbc.friction == pytest.approx(widened) and controller.mpc.friction == pytest.approx(widened)
    still = plan.contact_forces.copy()
    still[..., :2] = 0.0  # a reference asking for no friction keeps the controller's own margin
    controller.execute(Reference(type(plan)(**{**plan.__dict__, "contact_forces": still}), robot), 0.0)
    assert controller.wbc.friction == base and controller.mpc.friction == controller.mpc.p.friction

"""SimArm: trajectories are validated before anything moves, tracked, and stoppable."""
import math

import numpy as np
import pytest

from hardware.errors import HardwareError
from hardware.types import JointTrajectory, MotionState
from tests.hardware.helpers import run_until_done, smooth_trajectory, top_down_ik


def test_arm_starts_at_home_and_follows_a_trajectory(box_cell):
    arm = box_cell.robot.arm
    home = box_cell.description.home
    assert np.allclose(arm.joint_positions(), home, atol=1e-3)
    goal = home + np.array([0.4, -0.2, 0.2, 0.3, 0.2, 0.4])
    arm.execute(smooth_trajectory(arm, goal))
    status = run_until_done(box_cell)
    assert status.state == MotionState.SUCCEEDED
    assert status.max_tracking_error < 0.02
    assert np.allclose(arm.joint_positions(), goal, atol=0.01)


def test_out_of_limit_trajectory_is_refused_and_nothing_moves(box_cell):
    arm = box_cell.robot.arm
    before = arm.joint_positions()
    goal = before.copy()
    goal[1] = arm.limits.upper[1] + 0.2  # joint 2 beyond its revolute limit
    with pytest.raises(HardwareError) as err:
        arm.execute(smooth_trajectory(arm, goal, duration=3.0))
    assert err.value.reason == "joint_limits"
    assert "j2s6s200_joint_2" in str(err.value) and "\n" not in str(err.value)
    box_cell.robot.advance(0.5)
    assert arm.status().state == MotionState.IDLE
    assert np.allclose(arm.joint_positions(), before, atol=1e-4)


@pytest.mark.parametrize("broken", ["joint_count", "nan", "times", "names"])
def test_malformed_trajectories_are_refused(box_cell, broken):
    arm = box_cell.robot.arm
    good = smooth_trajectory(arm, arm.joint_positions() + 0.1, duration=1.0)
    names, times, positions = good.joint_names, good.times.copy(), good.positions.copy()
    if broken == "joint_count":
        names, positions = names[:5], positions[:, :5]
    elif broken == "nan":
        positions[3, 2] = np.nan
    elif broken == "times":
        times[4] = times[3]
    else:
        names = tuple(reversed(names))
    before = arm.joint_positions()
    with pytest.raises(HardwareError) as err:
        arm.execute(JointTrajectory(names, times, positions))
    assert err.value.reason == "bad_trajectory"
    box_cell.robot.advance(0.2)
    assert np.allclose(arm.joint_positions(), before, atol=1e-4)


def test_trajectory_far_from_the_measured_start_is_refused(box_cell):
    arm = box_cell.robot.arm
    start = arm.joint_positions() + np.array([0.0, 0.5, 0.0, 0.0, 0.0, 0.0])
    trajectory = JointTrajectory(arm.joint_names, np.array([0.0, 1.0]), np.stack([start, start]))
    with pytest.raises(HardwareError) as err:
        arm.execute(trajectory)
    assert err.value.reason == "start_mismatch"


def test_continuous_joints_accept_a_start_a_full_turn_away(box_cell):
    arm = box_cell.robot.arm
    q0 = arm.joint_positions()
    shifted = q0 - np.array([0.0, 0.0, 0.0, 2.0 * math.pi, 0.0, 0.0])
    goal = shifted + np.array([0.0, 0.0, 0.0, 0.3, 0.0, 0.0])
    times = np.linspace(0.0, 1.0, 26)
    arm.execute(JointTrajectory(arm.joint_names, times, shifted + (times / times[-1])[:, None] * (goal - shifted)))
    status = run_until_done(box_cell)
    assert status.state == MotionState.SUCCEEDED and status.max_tracking_error < 0.05
    assert abs(arm.joint_positions()[3] - (q0[3] + 0.3)) < 0.01  # moved 0.3 rad, not a turn


def test_stop_mid_trajectory_leaves_the_arm_still(box_cell):
    arm = box_cell.robot.arm
    goal = arm.joint_positions() + np.array([0.6, -0.3, 0.3, 0.0, 0.0, 0.0])
    arm.execute(smooth_trajectory(arm, goal, duration=3.0))
    box_cell.robot.advance(1.0)
    moving_from = arm.joint_positions()
    arm.stop()
    assert arm.status().state == MotionState.STOPPED
    box_cell.robot.advance(0.2)
    settled = arm.joint_positions()
    assert np.max(np.abs(settled - moving_from)) < 0.02  # halted right away, not carried on towards the goal
    box_cell.robot.advance(1.0)
    assert np.max(np.abs(arm.joint_positions() - settled)) < 1e-3
    assert np.max(np.abs(arm.joint_positions() - goal)) > 0.2


def test_too_fast_trajectory_is_refused(box_cell):
    arm = box_cell.robot.arm
    goal = arm.joint_positions() + np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.1])
    with pytest.raises(HardwareError) as err:
        arm.execute(smooth_trajectory(arm, goal, duration=0.05, rate=200.0))
    assert err.value.reason == "velocity_limits"


def test_driving_into_the_table_faults_and_holds(box_cell):
    arm = box_cell.robot.arm
    above = top_down_ik(box_cell, (0.15, -0.45, 0.20), arm.joint_positions())
    below_table = top_down_ik(box_cell, (0.15, -0.45, -0.15), above)
    arm.execute(smooth_trajectory(arm, above))
    assert run_until_done(box_cell).state == MotionState.SUCCEEDED
    arm.execute(smooth_trajectory(arm, below_table))
    status = run_until_done(box_cell)
    assert status.state == MotionState.FAULT and status.reason.startswith("tracking_error")
    held_at = arm.joint_positions()
    box_cell.robot.advance(0.5)
    assert np.max(np.abs(arm.joint_positions() - held_at)) < 0.01

"""SimGripper: a box between the fingers is held, survives a lift, and held() confirms it; the hold squeezes
with the pick's grip force."""
import pybullet

from hardware.robot_description import load_description
from hardware.types import MotionState
from tests.hardware.helpers import BOX_XY, run_until_done, smooth_trajectory, top_down_ik


def _close(cell, timeout=3.0):
    gripper = cell.robot.gripper
    gripper.close()
    waited = 0.0
    while gripper.status().moving and waited < timeout:
        cell.robot.advance(0.05)
        waited += 0.05
    return gripper.status()


def test_gripper_holds_a_box_and_held_is_true_after_lift(box_cell):
    arm, gripper = box_cell.robot.arm, box_cell.robot.gripper
    assert abs(gripper.status().opening - gripper.max_opening) < 1e-3
    home = arm.joint_positions()
    pre = top_down_ik(box_cell, (BOX_XY[0], BOX_XY[1], 0.20), home)
    grasp = top_down_ik(box_cell, (BOX_XY[0], BOX_XY[1], 0.055), pre)
    lifted = top_down_ik(box_cell, (BOX_XY[0], BOX_XY[1], 0.25), grasp)
    for goal in (pre, grasp):
        arm.execute(smooth_trajectory(arm, goal))
        assert run_until_done(box_cell).state == MotionState.SUCCEEDED
    status = _close(box_cell)
    assert status.holds_object and not status.moving
    assert 0.03 < status.opening < 0.08  # stopped on the 5.6 cm wide box
    arm.execute(smooth_trajectory(arm, lifted))
    assert run_until_done(box_cell).state == MotionState.SUCCEEDED
    box = box_cell.objects[0]
    assert box_cell.object_height(box) > 0.10
    assert box_cell.held(box)
    assert gripper.status().holds_object
    gripper.open()
    box_cell.robot.advance(1.5)
    assert box_cell.object_height(box) < 0.01  # dropped back onto the table
    assert not box_cell.held(box)


def test_closing_on_nothing_does_not_report_an_object(box_cell):
    status = _close(box_cell)
    assert not status.holds_object
    assert status.opening < 0.01
    assert status.reason == "closed_empty"


def test_open_to_a_width(box_cell):
    gripper = box_cell.robot.gripper
    _close(box_cell)
    gripper.open(0.08)
    box_cell.robot.advance(1.5)
    assert not gripper.status().moving
    assert abs(gripper.status().opening - 0.08) < 0.005


def _solver_iterations(cell) -> int:
    return pybullet.getPhysicsEngineParameters(physicsClientId=cell.client)["numSolverIterations"]


def test_the_hold_squeezes_with_the_grip_force_and_opening_restores_the_solver(box_cell):
    """At the usual 50 solver iterations the two fingers pressed on the box with 2.8 N together whatever the
    force asked; the hold's iterations let the pick's 6.25 N grip through (8.6 N measured)."""
    arm, gripper = box_cell.robot.arm, box_cell.robot.gripper
    home = arm.joint_positions()
    pre = top_down_ik(box_cell, (BOX_XY[0], BOX_XY[1], 0.20), home)
    for goal in (pre, top_down_ik(box_cell, (BOX_XY[0], BOX_XY[1], 0.055), pre)):
        arm.execute(smooth_trajectory(arm, goal))
        assert run_until_done(box_cell).state == MotionState.SUCCEEDED
    config = load_description().config
    gripper.close(config["motion"]["grip_force"])
    box_cell.robot.advance(2.5)
    assert gripper.status().holds_object
    assert _solver_iterations(box_cell) == config["physics"]["hold_solver_iterations"]
    contacts = pybullet.getContactPoints(bodyA=box_cell.robot_id, bodyB=box_cell.objects[0].body_id,
                                         physicsClientId=box_cell.client)
    assert sum(c[9] for c in contacts) > 6.0  # N, normal force of both fingers
    gripper.open()
    box_cell.robot.advance(0.1)
    assert _solver_iterations(box_cell) == config["physics"]["solver_iterations"]

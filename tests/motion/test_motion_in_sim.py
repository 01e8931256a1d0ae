"""A plan executed on the pybullet workcell (motion.execution, as the executive and the label trials run it)
brings the tool frame to the grasp pose."""
import numpy as np
import pybullet
import pytest

from hardware.types import MotionState
from motion.execution import Progress, run_steps
from motion.kinematics import tcp_from_grasp, top_down_grasp
from motion.planning import PickAndPlacePlanner

sim = pytest.importorskip("hardware.sim")

BOX_XY = (0.0, -0.45)


def rotation_error_deg(Ra, Rb):
    cos = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


@pytest.fixture
def box_cell():
    spec = sim.SceneSpec("one-box", 0, (sim.ObjectSpec("box", (BOX_XY[0], BOX_XY[1], None)),))
    with sim.SimWorkcell(spec, depth_noise=False) as cell:
        yield cell


def test_plan_executed_in_sim_reaches_the_grasp_pose_and_lifts(box_cell):
    cell = box_cell
    planner = PickAndPlacePlanner()
    box = cell.objects[0]
    T_object = cell.object_pose(box)
    # Close across the box's narrower horizontal side, halfway up it.
    lower, upper = np.array(pybullet.getAABB(box.body_id, -1, physicsClientId=cell.client))
    extent = upper - lower
    yaw = 0.0 if extent[0] < extent[1] else np.pi / 2
    grasp_z = max(planner.config.clearance_margin, upper[2] / 2.0)
    T_grasp = top_down_grasp([T_object[0, 3], T_object[1, 3], grasp_z], yaw)

    q_start = cell.robot.arm.joint_positions()
    plan = planner.plan(q_start, T_grasp, opening=min(0.11, float(np.min(extent[:2])) + 0.04))
    assert run_steps(cell.robot, list(plan.steps[:3])) == (Progress.DONE, None)  # open, pre_grasp, approach
    cell.robot.advance(0.5)  # let the tracking settle on the final sample

    T_tcp = cell.tcp_pose()
    T_expected = tcp_from_grasp(plan.T_base_grasp)
    assert np.linalg.norm(T_tcp[:3, 3] - T_expected[:3, 3]) < 0.005
    assert rotation_error_deg(T_tcp[:3, :3], T_expected[:3, :3]) < 2.0

    assert run_steps(cell.robot, [plan.step("close"), plan.step("lift")]) == (Progress.DONE, None)
    T_tcp = cell.tcp_pose()
    assert T_tcp[2, 3] == pytest.approx(grasp_z + planner.config.lift_height, abs=0.005)

"""Helpers for the simulation tests: a simple arm driver on the workcell itself.

The driver uses pybullet's own IK on the workcell's robot body, so these tests do
not depend on motion/ (written in parallel); it is a test double, not product code.
"""
from __future__ import annotations

import numpy as np
import pybullet

from hardware.types import JointTrajectory, MotionState

BOX_XY = (0.0, -0.45)


def smooth_trajectory(arm, q_goal, duration=None, rate=50.0) -> JointTrajectory:
    q0 = arm.joint_positions()
    q_goal = np.asarray(q_goal, dtype=float)
    if duration is None:
        duration = max(0.5, 2.0 * float(np.max(np.abs(q_goal - q0) / arm.limits.velocity)))
    times = np.linspace(0.0, duration, int(duration * rate) + 1)
    s = 0.5 - 0.5 * np.cos(np.pi * times / duration)
    return JointTrajectory(arm.joint_names, times, q0 + s[:, None] * (q_goal - q0))


def run_until_done(cell, timeout=20.0, dt=0.05):
    arm = cell.robot.arm
    waited = 0.0
    while arm.status().state == MotionState.MOVING and waited < timeout:
        cell.robot.advance(dt)
        waited += dt
    return arm.status()


def top_down_ik(cell, position, q_seed) -> np.ndarray:
    """Arm joint angles that put the end-effector origin at ``position`` pointing down, fingers closing along y."""
    client, robot = cell.client, cell.robot_id
    ex, ey = np.array([0.0, 0.0, -1.0]), np.array([0.0, 1.0, 0.0])
    R = np.stack([ex, ey, np.cross(ex, ey)], axis=1)
    w = np.sqrt(1.0 + np.trace(R)) / 2.0
    quaternion = [(R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w), w]
    movable = [j for j in range(pybullet.getNumJoints(robot, physicsClientId=client))
               if pybullet.getJointInfo(robot, j, physicsClientId=client)[2] != pybullet.JOINT_FIXED]
    info = [pybullet.getJointInfo(robot, j, physicsClientId=client) for j in movable]
    lower, upper = [i[8] for i in info], [i[9] for i in info]
    saved = [s[0] for s in pybullet.getJointStates(robot, movable, physicsClientId=client)]
    arm_joints = movable[:6]
    for j, q in zip(arm_joints, q_seed):
        pybullet.resetJointState(robot, j, q, physicsClientId=client)
    solution = pybullet.calculateInverseKinematics(
        robot, cell.end_effector_link, list(position), quaternion, lowerLimits=lower, upperLimits=upper,
        jointRanges=list(np.subtract(upper, lower)), restPoses=list(q_seed) + [0.0] * (len(movable) - 6),
        maxNumIterations=500, residualThreshold=1e-5, physicsClientId=client)
    for j, q in zip(movable, saved):
        pybullet.resetJointState(robot, j, q, physicsClientId=client)
    return np.array(solution[:6])

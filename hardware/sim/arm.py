"""The simulated Jaco2 arm: follows joint trajectories under position control, one control step per physics step.

``execute`` checks the whole trajectory before anything moves (names, shape,
finite values, time stamps, joint limits, velocity limits, start at the
measured position) and raises HardwareError with one line otherwise. Joints
1, 4 and 6 are continuous: any finite angle is allowed, and a trajectory that
starts a whole number of turns away from the measured angle is shifted by
those turns, so commanded and measured angles are compared unwrapped.
"""
from __future__ import annotations

import math

import numpy as np
import pybullet

from hardware.errors import HardwareReason
from hardware.trajectory_check import checked_trajectory, refuse
from hardware.types import JointLimits, JointTrajectory, MotionState, MotionStatus

START_TOLERANCE = 0.15  # rad; a trajectory must start this close to the measured position
VELOCITY_TOLERANCE = 1.10  # samples may imply up to 10 % above the joint speed limit
FAULT_TRACKING_ERROR = 0.05  # rad; free motion tracks within ~0.005 rad, more means the arm is blocked (collision)
POSITION_GAIN = 0.3
VELOCITY_GAIN = 1.0


class SimArm:
    """Position-controlled arm joints of one pybullet body; implements hardware.interfaces.Arm."""

    def __init__(self, world, body: int, joint_indices: list[int], joint_names: tuple[str, ...],
                 continuous: np.ndarray, lower: np.ndarray, upper: np.ndarray, velocity: np.ndarray,
                 effort: np.ndarray, home: np.ndarray):
        self._world = world
        self._body = body
        self._joints = list(joint_indices)
        self.joint_names = tuple(joint_names)
        self._continuous = np.asarray(continuous, dtype=bool)
        self.limits = JointLimits(lower=np.where(self._continuous, -np.inf, lower),
                                  upper=np.where(self._continuous, np.inf, upper),
                                  velocity=np.asarray(velocity, dtype=float))
        self._effort = np.asarray(effort, dtype=float)
        for index, q in zip(self._joints, home):
            pybullet.resetJointState(body, index, float(q), 0.0, physicsClientId=world.client)
        self._hold = np.array(home, dtype=float)
        self._trajectory: JointTrajectory | None = None
        self._positions: np.ndarray | None = None
        self._velocities: np.ndarray | None = None
        self._step = 0
        self._state = MotionState.IDLE
        self._elapsed = 0.0
        self._max_error = 0.0
        self._reason: HardwareReason | None = None
        self._detail = ""
        self._command(self._hold, np.zeros(len(self._joints)))
        world.add_controller(self._control)

    def joint_positions(self) -> np.ndarray:
        states = pybullet.getJointStates(self._body, self._joints, physicsClientId=self._world.client)
        return np.array([s[0] for s in states])

    def _validated(self, trajectory: JointTrajectory) -> tuple[np.ndarray, np.ndarray]:
        """The trajectory's positions (continuous joints unwrapped onto the measured angles) and velocities."""
        times, positions, velocities = checked_trajectory(trajectory, self.joint_names, self.limits, VELOCITY_TOLERANCE)
        measured = self.joint_positions()
        turns = np.where(self._continuous, np.round((measured - positions[0]) / (2.0 * math.pi)), 0.0)
        positions = positions + turns * 2.0 * math.pi
        offset = np.abs(positions[0] - measured)
        if np.any(offset > START_TOLERANCE):
            j = int(np.argmax(offset))
            refuse(HardwareReason.START_MISMATCH, f"it starts {offset[j]:.3f} rad away from the measured {self.joint_names[j]} "
                                           f"(tolerance {START_TOLERANCE} rad): plan from arm.joint_positions()")
        if velocities is None:
            velocities = np.gradient(positions, times, axis=0) if len(times) > 1 else np.zeros_like(positions)
        return positions, velocities

    def execute(self, trajectory: JointTrajectory) -> None:
        positions, velocities = self._validated(trajectory)
        self._trajectory = trajectory
        self._positions, self._velocities = positions, velocities
        self._step = 0
        self._elapsed = 0.0
        self._max_error = 0.0
        self._reason, self._detail = None, ""
        self._state = MotionState.MOVING

    def status(self) -> MotionStatus:
        return MotionStatus(self._state, self._elapsed, self._max_error, self._reason, self._detail)

    def stop(self) -> None:
        """Hold the measured position from the next control step on."""
        if self._state == MotionState.MOVING:
            self._state = MotionState.STOPPED
            self._reason, self._detail = HardwareReason.STOPPED, "halted by stop()"
        self._hold = self.joint_positions()
        self._command(self._hold, np.zeros(len(self._joints)))

    def _sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        times = self._trajectory.times
        q = np.array([np.interp(t, times, self._positions[:, j]) for j in range(len(self._joints))])
        v = np.array([np.interp(t, times, self._velocities[:, j]) for j in range(len(self._joints))])
        return q, v

    def _command(self, q: np.ndarray, v: np.ndarray) -> None:
        n = len(self._joints)
        pybullet.setJointMotorControlArray(
            self._body, self._joints, pybullet.POSITION_CONTROL, targetPositions=list(q), targetVelocities=list(v),
            forces=list(self._effort), positionGains=[POSITION_GAIN] * n, velocityGains=[VELOCITY_GAIN] * n,
            physicsClientId=self._world.client)

    def _control(self) -> None:
        """Runs before each physics step: command the sample due at the end of this step; check the last one."""
        if self._state != MotionState.MOVING:
            return
        if self._step > 0:
            due, _ = self._sample(self._step * self._world.dt)
            error = float(np.max(np.abs(due - self.joint_positions())))
            self._max_error = max(self._max_error, error)
            self._elapsed = self._step * self._world.dt
            if error > FAULT_TRACKING_ERROR:
                self._state = MotionState.FAULT
                self._reason = HardwareReason.TRACKING_ERROR
                self._detail = f"{error:.3f} rad behind the trajectory (blocked or collided)"
                self._hold = self.joint_positions()
                self._command(self._hold, np.zeros(len(self._joints)))
                return
            if self._elapsed >= self._trajectory.duration - 1e-9:
                self._state = MotionState.SUCCEEDED
                self._hold = self._positions[-1].copy()
                self._command(self._hold, np.zeros(len(self._joints)))
                return
        self._step += 1
        q, v = self._sample(self._step * self._world.dt)
        self._command(q, v)

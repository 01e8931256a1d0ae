"""Non-blocking drivers for one arm trajectory or one gripper command, shared by the motion leaves."""
from __future__ import annotations

from py_trees.common import Status

from executive.errors import CycleReason
from hardware.errors import HardwareError, HardwareReason
from hardware.interfaces import Robot
from hardware.types import JointTrajectory, MotionState

TRAJECTORY_MARGIN_S = 2.0  # robot seconds past a trajectory's duration before it counts as stuck
GRIPPER_MIN_S = 0.15  # robot seconds before "not moving" is believed (the fingers need a step to start)
GRIPPER_TIMEOUT_S = 3.0  # fingers squeezing an object may never report still; go on after this
# The reason of a motion that ended short when the adapter gave none.
UNEXPLAINED = {MotionState.FAULT: HardwareReason.DRIVER_ERROR, MotionState.STOPPED: HardwareReason.STOPPED,
               MotionState.IDLE: CycleReason.MOTION_IDLE}


class TrajectoryRun:
    """One trajectory on the arm: ``start`` commands it, ``poll`` returns (status, reason), ``halt`` stops it."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.active = False
        self._deadline = 0.0

    def start(self, trajectory: JointTrajectory) -> tuple[Status, str]:
        try:
            self.robot.arm.execute(trajectory)
        except HardwareError as exc:
            return Status.FAILURE, exc.reason
        self.active = True
        self._deadline = self.robot.now() + trajectory.duration + TRAJECTORY_MARGIN_S
        return Status.RUNNING, ""

    def poll(self) -> tuple[Status, str]:
        state = self.robot.arm.status()
        if state.state == MotionState.SUCCEEDED:
            self.active = False
            return Status.SUCCESS, ""
        if state.state in (MotionState.FAULT, MotionState.STOPPED, MotionState.IDLE):
            self.halt()  # after a fault too: whatever the adapter believes, the arm is told to hold still
            return Status.FAILURE, state.reason or UNEXPLAINED[state.state]
        if self.robot.now() > self._deadline:
            self.halt()
            return Status.FAILURE, CycleReason.MOTION_TIMEOUT
        return Status.RUNNING, ""

    def halt(self) -> None:
        if self.active:
            self.robot.arm.stop()
            self.active = False


class GripperRun:
    """One gripper command: open (to a width, fully when None) or close (with a force limit, N)."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self._t0 = 0.0

    def start(self, action: str, width: float | None = None, force: float | None = None) -> tuple[Status, str]:
        try:
            if action == "close":
                self.robot.gripper.close(force)
            else:
                self.robot.gripper.open(width)
        except HardwareError as exc:
            return Status.FAILURE, exc.reason
        self._t0 = self.robot.now()
        return Status.RUNNING, ""

    def poll(self) -> tuple[Status, str]:
        elapsed = self.robot.now() - self._t0
        if elapsed >= GRIPPER_TIMEOUT_S or (elapsed >= GRIPPER_MIN_S and not self.robot.gripper.status().moving):
            return Status.SUCCESS, ""
        return Status.RUNNING, ""

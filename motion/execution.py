"""Running a plan's steps on a robot without blocking: one trajectory or one gripper command at a time.

``TrajectoryRun`` and ``GripperRun`` start one command and ``poll()`` says where it stands; ``PhaseRun``
runs steps one after the other. The executive's leaves poll them once a tick; ``run_steps`` (the offline
label trials) polls them in a loop that lets robot time pass. One way of following a motion, so a trial
and a cycle judge it alike.

Every poll returns ``(Progress, reason)``; the reason (a HardwareReason or PlanningReason) is set when
the command failed. A trajectory that ends short for any reason is followed by ``arm.stop()``: an adapter
that reports a fault does not vouch that the arm stopped.
"""
from __future__ import annotations

from enum import Enum

from hardware.errors import HardwareError, HardwareReason, ReasonCode
from hardware.interfaces import Robot
from hardware.types import JointTrajectory, MotionState
from motion.errors import PlanningReason
from motion.planning import PlanStep

TRAJECTORY_MARGIN_S = 2.0  # robot seconds past a trajectory's duration before it counts as stuck
GRIPPER_MIN_S = 0.15  # robot seconds before "not moving" is believed (the fingers need a step to start)
GRIPPER_TIMEOUT_S = 3.0  # fingers squeezing an object may never report still; go on after this
# The reason of a motion that ended short when the adapter gave none.
UNEXPLAINED = {MotionState.FAULT: HardwareReason.DRIVER_ERROR, MotionState.STOPPED: HardwareReason.STOPPED,
               MotionState.IDLE: PlanningReason.MOTION_IDLE}


class Progress(Enum):
    RUNNING = "running"
    DONE = "done"
    FAILED = "failed"


Polled = tuple[Progress, ReasonCode | None]


class TrajectoryRun:
    """One trajectory on the arm: ``start`` commands it, ``poll`` follows it, ``halt`` stops it."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.active = False
        self._deadline = 0.0

    def start(self, trajectory: JointTrajectory) -> Polled:
        try:
            self.robot.arm.execute(trajectory)
        except HardwareError as exc:
            return Progress.FAILED, exc.reason
        self.active = True
        self._deadline = self.robot.now() + trajectory.duration + TRAJECTORY_MARGIN_S
        return Progress.RUNNING, None

    def poll(self) -> Polled:
        state = self.robot.arm.status()
        if state.state == MotionState.SUCCEEDED:
            self.active = False
            return Progress.DONE, None
        if state.state in (MotionState.FAULT, MotionState.STOPPED, MotionState.IDLE):
            self.halt()
            return Progress.FAILED, state.reason or UNEXPLAINED[state.state]
        if self.robot.now() > self._deadline:
            self.halt()
            return Progress.FAILED, PlanningReason.MOTION_TIMEOUT
        return Progress.RUNNING, None

    def halt(self) -> None:
        if self.active:
            self.robot.arm.stop()
            self.active = False


class GripperRun:
    """One gripper command: open (to a width, fully when None) or close (with a force limit, N)."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self._t0 = 0.0

    def start(self, action: str, width: float | None = None, force: float | None = None) -> Polled:
        try:
            if action == "close":
                self.robot.gripper.close(force)
            else:
                self.robot.gripper.open(width)
        except HardwareError as exc:
            return Progress.FAILED, exc.reason
        self._t0 = self.robot.now()
        return Progress.RUNNING, None

    def poll(self) -> Polled:
        elapsed = self.robot.now() - self._t0
        if elapsed >= GRIPPER_TIMEOUT_S or (elapsed >= GRIPPER_MIN_S and not self.robot.gripper.status().moving):
            return Progress.DONE, None
        return Progress.RUNNING, None


class PhaseRun:
    """Steps of a plan, one after the other; ``current`` names the step that runs (or failed)."""

    def __init__(self, robot: Robot, steps: list[PlanStep]):
        self.steps = steps
        self._trajectory = TrajectoryRun(robot)
        self._gripper = GripperRun(robot)
        self._index = -1
        self._running: TrajectoryRun | GripperRun | None = None

    @property
    def current(self) -> PlanStep | None:
        return self.steps[self._index] if 0 <= self._index < len(self.steps) else None

    def poll(self) -> Polled:
        """Start the first step, follow it, start the next once it is done, ... until all are done or one fails."""
        progress, reason = (Progress.DONE, None) if self._running is None else self._running.poll()
        while progress == Progress.DONE:
            self._index += 1
            if self._index >= len(self.steps):
                return Progress.DONE, None
            progress, reason = self._start(self.steps[self._index])
        return progress, reason

    def _start(self, step: PlanStep) -> Polled:
        if step.trajectory is not None:
            self._running = self._trajectory
            return self._trajectory.start(step.trajectory)
        self._running = self._gripper
        return self._gripper.start(step.gripper.action, width=step.gripper.width, force=step.gripper.force)

    def halt(self) -> None:
        self._trajectory.halt()


def run_steps(robot: Robot, steps: list[PlanStep], dt: float = 0.05) -> Polled:
    """Run ``steps`` to their end, letting ``dt`` seconds of robot time pass between polls (blocking)."""
    run = PhaseRun(robot, steps)
    while True:
        progress, reason = run.poll()
        if progress != Progress.RUNNING:
            return progress, reason
        robot.advance(dt)

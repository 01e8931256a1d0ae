"""motion.execution on a scripted robot: a fault ends the steps with its reason and the arm is told to stop;
a trajectory that never ends times out; the steps run in order."""
from __future__ import annotations

import numpy as np

from hardware.errors import HardwareReason
from hardware.types import JointTrajectory, MotionState, MotionStatus
from motion.errors import PlanningReason
from motion.execution import Progress, run_steps
from motion.planning import GripperCommand, PlanStep


class ScriptedArm:
    """Each trajectory runs ``moving_polls`` polls, then ends as ``end`` (FAULT with a reason, or SUCCEEDED)."""

    def __init__(self, end: MotionStatus, moving_polls: int = 3):
        self.end, self.moving_polls = end, moving_polls
        self.log: list[str] = []
        self._polls = 0

    def execute(self, trajectory) -> None:
        self.log.append("execute")
        self._polls = 0

    def status(self) -> MotionStatus:
        self._polls += 1
        return MotionStatus(MotionState.MOVING) if self._polls <= self.moving_polls else self.end

    def stop(self) -> None:
        self.log.append("stop")


class ScriptedGripper:
    def __init__(self, log):
        self.log = log

    def open(self, width=None):
        self.log.append("open")

    def close(self, force=None):
        self.log.append("close")

    def status(self):
        return type("S", (), {"moving": False})()


class Clock:
    def __init__(self):
        self.t = 0.0

    def now(self):
        return self.t

    def advance(self, dt):
        self.t += dt


def robot_with(arm):
    clock = Clock()
    return type("R", (), {"arm": arm, "gripper": ScriptedGripper(arm.log), "now": clock.now, "advance": clock.advance})()


def trajectory(duration=1.0):
    times = np.linspace(0.0, duration, 5)
    return JointTrajectory(tuple(f"j{i}" for i in range(6)), times, np.zeros((5, 6)))


STEPS = [PlanStep("open", "pick", gripper=GripperCommand("open", width=0.05)),
         PlanStep("approach", "pick", trajectory=trajectory()),
         PlanStep("close", "pick", gripper=GripperCommand("close"))]


def test_steps_run_in_order_to_their_end():
    arm = ScriptedArm(MotionStatus(MotionState.SUCCEEDED))
    assert run_steps(robot_with(arm), STEPS) == (Progress.DONE, None)
    assert arm.log == ["open", "execute", "close"]


def test_a_fault_ends_the_steps_with_its_reason_and_the_arm_is_told_to_stop():
    arm = ScriptedArm(MotionStatus(MotionState.FAULT, reason=HardwareReason.DRIVER_ERROR, detail="aborted"))
    assert run_steps(robot_with(arm), STEPS) == (Progress.FAILED, HardwareReason.DRIVER_ERROR)
    assert arm.log == ["open", "execute", "stop"]  # the close never ran


def test_a_trajectory_that_never_ends_times_out_and_is_stopped():
    arm = ScriptedArm(MotionStatus(MotionState.SUCCEEDED), moving_polls=10**6)
    assert run_steps(robot_with(arm), STEPS[1:2]) == (Progress.FAILED, PlanningReason.MOTION_TIMEOUT)
    assert arm.log == ["execute", "stop"]

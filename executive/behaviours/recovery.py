"""Recovery leaves: open the gripper, retreat straight up, go home (also the start of every attempt)."""
from __future__ import annotations

import numpy as np
from py_trees.common import Status
from py_trees.ports import PortInformation

from executive.behaviours.ports import NumberPort
from executive.behaviours.base import StageBehaviour
from motion.execution import GripperRun, Progress, TrajectoryRun


OPEN_TOLERANCE = 0.002  # m short of the maximum opening that counts as already open


class OpenGripper(StageBehaviour):
    """Opens the gripper fully and waits until the fingers stop (at once when it is already open)."""

    STAGE = "open_gripper"
    INPUT_PORTS: dict = {}
    OUTPUT_PORTS: dict = {}

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self._gripper = GripperRun(self.stack.robot)

    def initialise(self) -> None:
        state = self.stack.robot.gripper.status()
        self._already_open = not state.moving and state.opening >= self.stack.robot.gripper.max_opening - OPEN_TOLERANCE
        if not self._already_open:
            self._started = self._gripper.start("open")

    def update(self) -> Status:
        if self._already_open:
            return Status.SUCCESS
        progress, reason = self._started
        if progress == Progress.FAILED:
            return self.fail(reason, f"the gripper refused to open: {reason}")
        return Status.SUCCESS if self._gripper.poll()[0] == Progress.DONE else Status.RUNNING


class _PlannedMotion(StageBehaviour):
    """A leaf that plans one trajectory in the worker, then runs it; subclasses say which (or None: nothing to do)."""

    INPUT_PORTS: dict
    OUTPUT_PORTS: dict = {}

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self._run = TrajectoryRun(self.stack.robot)

    def initialise(self) -> None:
        self._moving = False
        self._idle = not self._motion_needed()
        if not self._idle:
            self.start_work(self._plan, self.stack.robot.arm.joint_positions())

    def update(self) -> Status:
        if self._idle:
            return Status.SUCCESS
        if not self._moving:
            status, trajectory = self.poll_work()
            if status != Status.SUCCESS:
                return status
            progress, reason = self._run.start(trajectory)
            if progress == Progress.FAILED:
                return self.fail(reason, f"the arm refused the {self.label} trajectory: {reason}")
            self._moving = True
            return Status.RUNNING
        progress, reason = self._run.poll()
        if progress == Progress.FAILED:
            return self.fail(reason, f"{self.label} motion failed: {reason}")
        return Status.SUCCESS if progress == Progress.DONE else Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        super().terminate(new_status)
        if new_status == Status.INVALID:
            self._run.halt()

    def _motion_needed(self) -> bool:
        return True


class Retreat(_PlannedMotion):
    """Moves the tool straight up by ``distance`` metres."""

    STAGE = "retreat"
    INPUT_PORTS = {"distance": NumberPort(float, description="m, straight up", default_value=0.10, low=0.0, high=0.5)}

    def _plan(self, q_start: np.ndarray):
        return self.stack.planner.retreat(q_start, distance=self.get_input("distance"))


class GoHome(_PlannedMotion):
    """Moves the arm to its home joints (out of the camera's view); succeeds at once when already there."""

    STAGE = "go_home"
    INPUT_PORTS = {"tolerance": NumberPort(float, description="rad per joint counted as home", default_value=0.02,
                                         low=0.001, high=0.5)}

    def _motion_needed(self) -> bool:
        offset = np.asarray(self.stack.robot.arm.joint_positions()) - self.stack.home
        offset = (offset + np.pi) % (2 * np.pi) - np.pi  # continuous joints: a full turn away is home too
        return bool(np.max(np.abs(offset)) > self.get_input("tolerance"))

    def _plan(self, q_start: np.ndarray):
        return self.stack.planner.move_to(q_start, self.stack.home)

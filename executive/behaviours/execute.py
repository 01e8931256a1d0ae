"""Execute: run the steps of one phase of the plan (pick, lift or place) on the arm and gripper, polling."""
from __future__ import annotations

from py_trees.common import Status
from py_trees.ports import PortInformation

from executive.behaviours.base import StageBehaviour
from executive.behaviours.motion_control import GripperRun, TrajectoryRun
from executive.errors import CycleReason
from motion.planning import PHASES, PickPlacePlan


class Execute(StageBehaviour):
    """Starts each step's trajectory (``arm.execute``) or gripper command and polls it until done.

    Pre-empted (terminate INVALID), it stops the arm at once. Fails with the
    arm's reason (``tracking_error``, ``driver_error``, ``stopped``, ``motion_timeout`` ...).
    """

    STAGE = "execute"
    INPUT_PORTS = {
        "plan": PortInformation(PickPlacePlan),
        "phase": PortInformation(str, description="pick | lift | place", default_value="pick"),
    }
    OUTPUT_PORTS: dict = {}

    def setup(self, **kwargs) -> None:
        super().setup(**kwargs)
        self._trajectory = TrajectoryRun(self.stack.robot)
        self._gripper = GripperRun(self.stack.robot)

    def initialise(self) -> None:
        self._phase = self.get_input("phase")
        self._steps = [step for step in self.get_input("plan").steps if step.phase == self._phase]
        self._index = -1
        self._running = None

    def _start_next(self) -> tuple[Status, str]:
        self._index += 1
        if self._index >= len(self._steps):
            return Status.SUCCESS, ""
        step = self._steps[self._index]
        if step.trajectory is not None:
            self._running = self._trajectory
            return self._trajectory.start(step.trajectory)
        self._running = self._gripper
        command = step.gripper
        return self._gripper.start(command.action, width=command.width, force=command.force)

    def update(self) -> Status:
        if self._phase not in PHASES:
            return self.fail(CycleReason.BAD_PHASE, f"phase {self._phase!r} is not one of {', '.join(PHASES)}")
        if not self._steps:
            return self.fail(CycleReason.EMPTY_PHASE, f"the plan has no {self._phase} steps")
        status, reason = (Status.SUCCESS, "") if self._running is None else self._running.poll()
        while status == Status.SUCCESS:
            status, reason = self._start_next()
            if self._index >= len(self._steps):
                return Status.SUCCESS
        if status == Status.FAILURE:
            step = self._steps[self._index].name
            return self.fail(reason, f"{self._phase} step {step!r} failed: {reason}")
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID:
            self._trajectory.halt()

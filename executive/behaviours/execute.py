"""Execute: run the steps of one phase of the plan (pick, lift, carry or place) on the arm and gripper, polling."""
from __future__ import annotations

from py_trees.common import Status
from py_trees.ports import PortInformation

from executive.behaviours.base import StageBehaviour
from executive.errors import CycleReason
from motion.execution import PhaseRun, Progress
from motion.planning import PHASES, PickPlacePlan


class Execute(StageBehaviour):
    """Starts each step's trajectory (``arm.execute``) or gripper command and polls it until done.

    Pre-empted (terminate INVALID), it stops the arm at once. Fails with the
    arm's reason (``tracking_error``, ``driver_error``, ``stopped``, ``motion_timeout`` ...).
    """

    STAGE = "execute"
    INPUT_PORTS = {
        "plan": PortInformation(PickPlacePlan),
        "phase": PortInformation(str, description="pick | lift | carry | place", default_value="pick"),
    }
    OUTPUT_PORTS: dict = {}

    def initialise(self) -> None:
        self._phase = self.get_input("phase")
        self._run = PhaseRun(self.stack.robot, [s for s in self.get_input("plan").steps if s.phase == self._phase])

    def update(self) -> Status:
        if self._phase not in PHASES:
            return self.fail(CycleReason.BAD_PHASE, f"phase {self._phase!r} is not one of {', '.join(PHASES)}")
        if not self._run.steps:
            return self.fail(CycleReason.EMPTY_PHASE, f"the plan has no {self._phase} steps")
        progress, reason = self._run.poll()
        if progress == Progress.FAILED:
            return self.fail(reason, f"{self._phase} step {self._run.current.name!r} failed: {reason}")
        return Status.SUCCESS if progress == Progress.DONE else Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID:
            self._run.halt()

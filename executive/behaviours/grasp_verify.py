"""GraspVerify: after the lift, and again after the carry before the release, check from the gripper's own
state that the object is still held."""
from __future__ import annotations

from py_trees.common import Status
from py_trees.ports import PortInformation

from executive.behaviours.base import StageBehaviour
from executive.behaviours.ports import NumberPort
from executive.errors import CycleReason
from perception.types import Grasp2D


class GraspVerify(StageBehaviour):
    """Waits ``settle_s`` of robot time (a slipping object needs a moment to fall) and for the
    fingers to come to rest (at most ``timeout_s``), then asks the gripper.

    Fails with ``empty_grasp`` (fingers closed on nothing), ``grasp_slipped``
    (no longer holding) or ``gripper_unsettled`` (the fingers never came to rest); then the grasp it
    verified (the candidate and what was executed of it) joins ``failed_grasps``, which the next attempt
    tries last.
    """

    STAGE = "grasp_verify"
    INPUT_PORTS = {
        "settle_s": NumberPort(float, description="robot seconds to wait before checking", default_value=0.3, low=0.0, high=30.0),
        "min_opening": NumberPort(float, description="m; a closer grip holds nothing", default_value=0.004, low=0.0, high=0.1),
        "timeout_s": NumberPort(float, description="robot seconds to wait for the fingers to rest", default_value=2.0,
                               low=0.1, high=60.0),
        "raw_grasp": PortInformation(Grasp2D, description="the candidate as the network proposed it"),
        "grasp": PortInformation(Grasp2D, description="the grasp executed (corrected or raw)"),
        "failed_before": PortInformation(tuple, description="Grasp2D that failed earlier in this cycle"),
    }
    OUTPUT_PORTS = {"failed_after": PortInformation(tuple, description="those, and this grasp if it failed")}

    def initialise(self) -> None:
        self._t0 = self.stack.robot.now()

    def fail(self, reason: CycleReason, message: str = "") -> Status:
        tried = [self.get_input("raw_grasp")]
        if self.get_input("grasp") != tried[0]:
            tried.append(self.get_input("grasp"))
        self._set_output("failed_after", tuple(self.get_input("failed_before")) + tuple(tried))
        return super().fail(reason, message)

    def update(self) -> Status:
        waited = self.stack.robot.now() - self._t0
        if waited < self.get_input("settle_s"):
            return Status.RUNNING
        state = self.stack.robot.gripper.status()
        if state.moving:
            if waited < self.get_input("timeout_s"):
                return Status.RUNNING
            return self.fail(CycleReason.GRIPPER_UNSETTLED, f"the fingers still move {waited:.1f} s after the lift")
        if state.opening <= self.get_input("min_opening"):
            return self.fail(CycleReason.EMPTY_GRASP, f"the fingers closed to {state.opening * 1000:.1f} mm: nothing between them")
        if not state.holds_object:
            return self.fail(CycleReason.GRASP_SLIPPED, state.detail or "the gripper no longer holds the object")
        return Status.SUCCESS

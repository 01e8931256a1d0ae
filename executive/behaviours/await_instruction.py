"""AwaitInstruction: wait for the next accepted grasp instruction; UntilCancelled: the cycle's cancel guard."""
from __future__ import annotations

from py_trees.common import Status
from py_trees.ports import PortInformation

from executive.behaviours.base import NO_REASON, REASON_PORT, StageBehaviour
from executive.instructions import Instruction
from perception.types import TargetSighting


class AwaitInstruction(StageBehaviour):
    """RUNNING until an instruction is queued; then starts its cycle: outputs the instruction and the cycle's
    empty memory (no grasp has failed, the target has not been seen, no reason)."""

    INPUT_PORTS: dict = {}
    OUTPUT_PORTS = {
        "instruction": PortInformation(Instruction, description="the instruction this cycle serves"),
        "failed_grasps": PortInformation(tuple, description="Grasp2D that failed in this cycle: none yet"),
        "sighting": PortInformation(TargetSighting, description="where the target was last seen: nowhere yet"),
    }

    def update(self) -> Status:
        instruction = self.stack.instructions.take_next()
        if instruction is None:
            return Status.RUNNING
        self._set_output(REASON_PORT, NO_REASON)
        self._set_output("instruction", instruction)
        self._set_output("failed_grasps", ())
        self._set_output("sighting", TargetSighting())
        self.stack.events.emit("cycle", id=instruction.id, status="started", **instruction.describe())
        return Status.SUCCESS


class UntilCancelled(StageBehaviour):
    """RUNNING while the instruction stands; FAILURE (reason "cancelled" or "stopped") once it is withdrawn.

    Placed first in a Parallel beside the attempt, so the attempt is pre-empted
    (its running leaf terminated, a moving arm stopped) in the tick that sees it.
    """

    INPUT_PORTS = {"instruction": PortInformation(Instruction)}
    OUTPUT_PORTS: dict = {}

    def update(self) -> Status:
        instruction = self.get_input("instruction")
        reason = self.stack.instructions.cancel_reason(instruction.id)
        if reason is None:
            return Status.RUNNING
        return self.fail(reason, f"instruction {instruction.id} was withdrawn ({reason})")

"""AwaitInstruction: wait for the next accepted grasp instruction; UntilCancelled: the cycle's cancel guard."""
from __future__ import annotations

from py_trees.common import Status
from py_trees.ports import PortInformation

from executive.behaviours.base import StageBehaviour
from executive.instructions import Instruction
from executive.stack import CycleRecord


class AwaitInstruction(StageBehaviour):
    """RUNNING until an instruction is queued; then starts its cycle record and outputs it."""

    INPUT_PORTS: dict = {}
    OUTPUT_PORTS = {"instruction": PortInformation(Instruction, description="the instruction this cycle serves")}

    def update(self) -> Status:
        instruction = self.stack.instructions.take_next()
        if instruction is None:
            return Status.RUNNING
        self.stack.cycle = CycleRecord(instruction_id=instruction.id, started=self.stack.robot.now())
        self._reason_board.set(None)
        self._set_output("instruction", instruction)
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

"""ReportResult: the one result event of a cycle (and its image with --save-images); frees the instruction."""
from __future__ import annotations

from py_trees.common import Status
from py_trees.ports import PortInformation

from executive.behaviours.base import StageBehaviour
from executive.errors import CycleReason
from executive.events import grasp_record
from executive.images import save_cycle_image
from executive.instructions import Instruction


class ReportResult(StageBehaviour):
    """Emits ``result`` with success, reason (the blackboard's ``/reason`` on failure), grasps and timings."""

    INPUT_PORTS = {
        "instruction": PortInformation(Instruction),
        "success": PortInformation(bool, description="whether this branch reports a success", default_value=True),
    }
    OUTPUT_PORTS: dict = {}

    def update(self) -> Status:
        instruction = self.get_input("instruction")
        success = self.get_input("success")
        cycle = self.stack.cycle
        reason = "" if success else (self._reason_board.get() or CycleReason.FAILED)
        fields = {
            "id": instruction.id,
            "success": success,
            "reason": reason,
            "instruction": instruction.describe(),
        }
        if cycle is not None:
            if not success and cycle.reason == reason:
                fields["message"] = cycle.message
            fields.update(
                attempts=cycle.attempts,
                raw_grasp=grasp_record(cycle.raw_grasp, cycle.raw_pose),
                corrected_grasp=grasp_record(cycle.corrected_grasp, cycle.corrected_pose),
                corrections=cycle.correction_reasons,
                timings_ms={stage: round(ms, 3) for stage, ms in cycle.timings_ms.items()},
                robot_s=round(self.stack.robot.now() - cycle.started, 4),
            )
            if self.stack.image_dir is not None and cycle.frame is not None:
                mask = cycle.mask.mask if cycle.mask is not None else None
                fields["image"] = str(
                    save_cycle_image(
                        self.stack.image_dir, instruction.id, cycle.frame.rgb, mask, cycle.raw_grasp, cycle.corrected_grasp
                    )
                )
        self.stack.events.emit("result", to=instruction.client, **fields)
        self.stack.instructions.finish(instruction.id)
        self.stack.cycle = None
        return Status.SUCCESS

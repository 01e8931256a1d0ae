"""ReportResult: the one result event of a cycle (and its image with --save-images); frees the instruction."""
from __future__ import annotations

from py_trees.common import Status
from py_trees.ports import NoDataAvailable, PortInformation

from executive.behaviours.base import StageBehaviour
from executive.images import save_cycle_image
from executive.instructions import Instruction
from executive.results import grasp_from_record
from hardware.types import RGBDFrame
from perception.types import TargetMask


class ReportResult(StageBehaviour):
    """Emits ``result``: success, and on failure the reason (a withdrawal, else the last failed stage's), the
    grasps, corrections and timings that the cycle's events gave (executive.results).

    With --save-images it also draws the cycle's ``frame`` and ``mask`` (when this cycle produced them)
    with the raw and corrected grasps.
    """

    INPUT_PORTS = {
        "instruction": PortInformation(Instruction),
        "success": PortInformation(bool, description="whether this branch reports a success", default_value=True),
        "frame": PortInformation(RGBDFrame, required=False, description="the latest frame, drawn with --save-images"),
        "mask": PortInformation(TargetMask, required=False, description="the latest target mask, drawn with it"),
    }
    OUTPUT_PORTS: dict = {}

    def update(self) -> Status:
        instruction = self.get_input("instruction")
        withdrawn = self.stack.instructions.cancel_reason(instruction.id)
        failure = (withdrawn, f"instruction {instruction.id} was withdrawn ({withdrawn})") if withdrawn else None
        summary = self.stack.results.summary_of(instruction.id)
        fields = self.stack.results.result(instruction, self.get_input("success"), self.stack.robot.now(), failure)
        if self.stack.image_dir is not None and summary is not None and summary.perceived:
            mask = self._optional("mask") if summary.targeted else None
            fields["image"] = str(save_cycle_image(
                self.stack.image_dir, instruction.id, self._optional("frame").rgb,
                mask.mask if mask is not None else None,
                grasp_from_record(summary.raw_grasp), grasp_from_record(summary.corrected_grasp),
            ))
        self.stack.events.emit("result", to=instruction.client, **fields)
        self.stack.instructions.finish(instruction.id)
        return Status.SUCCESS

    def _optional(self, port: str):
        try:
            return self.get_input(port)
        except NoDataAvailable:
            return None

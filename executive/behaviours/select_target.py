"""SelectTarget: the target's mask (click -> point prompt; category -> detector box -> box prompt) and its grasp candidates."""
from __future__ import annotations

from py_trees.common import Status
from py_trees.ports import PortInformation

from executive.behaviours.base import StageBehaviour
from executive.instructions import Instruction
from hardware.types import RGBDFrame
from perception.detector import find_category
from perception.errors import PerceptionError
from perception.segmentation import BoxPrompt, PointPrompt
from perception.selection import select_grasps
from perception.types import GraspMaps, TargetMask


class SelectTarget(StageBehaviour):
    """Outputs the target mask, up to ``k`` grasp candidates inside it (best first) and candidate index 0.

    Fails with the perception reason: ``no_object_at_point`` (a click on the
    table), ``target_not_found`` (category not detected), or
    ``no_grasp_candidates`` (the network proposes nothing inside the mask).
    """

    STAGE = "select_target"
    INPUT_PORTS = {
        "instruction": PortInformation(Instruction),
        "frame": PortInformation(RGBDFrame),
        "maps": PortInformation(GraspMaps),
        "k": PortInformation(int, description="grasp candidates to keep", default_value=5),
    }
    OUTPUT_PORTS = {
        "mask": PortInformation(TargetMask),
        "candidates": PortInformation(list, description="Grasp2D candidates inside the mask, best first"),
        "candidate_index": PortInformation(int, description="the candidate being tried"),
    }

    def initialise(self) -> None:
        self.start_work(
            self._select, self.get_input("instruction"), self.get_input("frame"), self.get_input("maps"), self.get_input("k")
        )

    def _select(self, instruction: Instruction, frame: RGBDFrame, maps: GraspMaps, k: int):
        if instruction.op == "click":
            prompt = PointPrompt(instruction.u, instruction.v)
        else:
            box = find_category(self.stack.detector.detect(frame), instruction.category).box
            prompt = BoxPrompt(*box)
        mask = self.stack.segment(frame, prompt)
        return mask, select_grasps(maps, mask, k=k)

    def update(self) -> Status:
        if not self.work_done():
            return Status.RUNNING
        try:
            mask, candidates = self.work_result()
        except PerceptionError as exc:
            return self.fail(exc.reason, str(exc))
        if self.stack.cycle is not None:
            self.stack.cycle.mask = mask
        if not candidates:
            return self.fail("no_grasp_candidates", "the grasp network proposes no grasp inside the target mask")
        self._set_output("mask", mask)
        self._set_output("candidates", list(candidates))
        self._set_output("candidate_index", 0)
        return Status.SUCCESS

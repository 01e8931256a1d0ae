"""CorrectPose: correct the current grasp candidate with the target mask and lift it to a base-frame pose.

UseRawGrasp is its recovery (and the ablation's only pose stage): the
candidate as the network gave it, lifted the same way.
"""
from __future__ import annotations

from dataclasses import replace

from py_trees.common import Status
from py_trees.ports import PortInformation

from executive.behaviours.base import StageBehaviour
from executive.errors import CycleReason
from executive.events import grasp_record
from hardware.types import RGBDFrame
from perception.correction import CorrectionParams, correct_grasp
from perception.errors import PerceptionError
from perception.lift import SUPPORT_NOISE, LiftParams, lift_grasp, pixels_for_distance
from perception.selection import repeats
from perception.types import Grasp2D, GraspPose, TargetMask, executed_grasp

REFERENCE_WIDTH_PX = 640  # image width the correction's pixel margin is given for

_INPUTS = {
    "frame": PortInformation(RGBDFrame),
    "mask": PortInformation(TargetMask),
    "candidates": PortInformation(list),
    "candidate_index": PortInformation(int),
}
_OUTPUTS = {
    "raw_grasp": PortInformation(Grasp2D, description="the candidate as the network proposed it"),
    "grasp": PortInformation(Grasp2D, description="the grasp to execute (corrected or raw)"),
    "grasp_pose": PortInformation(GraspPose, description="the grasp in the robot base frame"),
}


class _PoseStage(StageBehaviour):
    def initialise(self) -> None:
        index = self.get_input("candidate_index")
        candidates = self.get_input("candidates")
        self._raw = candidates[index] if 0 <= index < len(candidates) else None
        if self._raw is not None:
            self.start_work(self._pose, self._raw, self.get_input("frame"), self.get_input("mask"))

    def _lift(self, grasp: Grasp2D, frame: RGBDFrame, mask: TargetMask) -> GraspPose:
        # A flat object's grasp goes no lower than the planner accepts (its table clearance plus the depth
        # noise), so low toys are grasped near the table instead of being refused by the plan.
        clearance = self.stack.planner.config.clearance_margin + SUPPORT_NOISE
        return lift_grasp(grasp, frame, mask=mask.mask, max_opening=self.stack.robot.gripper.max_opening,
                          params=LiftParams(min_clearance=clearance))

    def update(self) -> Status:
        if self._raw is None:
            return self.fail(CycleReason.CANDIDATES_EXHAUSTED, "no grasp candidate left to try")
        status, outcome = self.poll_work()
        return self._finish(outcome) if status == Status.SUCCESS else status

    def _write(self, grasp: Grasp2D, pose: GraspPose) -> None:
        self._set_output("raw_grasp", self._raw)
        self._set_output("grasp", grasp)
        self._set_output("grasp_pose", pose)


class CorrectPose(_PoseStage):
    """Fails with the correction's reason when it is degenerate (no correction made), or with
    ``repeats_failed_grasp`` when the corrected grasp is one of ``failed_grasps``, so the raw grasp can
    take over. Its end event carries the correction's outcome and both grasps, for the result."""

    STAGE = "correct_pose"
    INPUT_PORTS = {**_INPUTS, "failed_grasps": PortInformation(tuple, description="Grasp2D that failed in this cycle")}
    OUTPUT_PORTS = _OUTPUTS

    def _params(self, raw: Grasp2D, frame: RGBDFrame, mask: TargetMask) -> CorrectionParams:
        """The stack's parameters for this image: the width bound is the gripper's opening in pixels at
        the object, and the margin (given for the 640 px wide camera) scales with the image width."""
        base = self.stack.correction_params
        try:
            max_width_px = pixels_for_distance(frame, raw.center, self.stack.robot.gripper.max_opening, mask)
        except PerceptionError:
            max_width_px = base.max_width_px
        return replace(base, max_width_px=max_width_px, margin_px=base.margin_px * frame.width / REFERENCE_WIDTH_PX)

    def _pose(self, raw: Grasp2D, frame: RGBDFrame, mask: TargetMask):
        result = correct_grasp(raw, mask, self._params(raw, frame, mask))
        try:
            raw_pose = self._lift(raw, frame, mask)  # for the report: where the uncorrected grasp would have gone
        except PerceptionError:
            raw_pose = None
        if not result.corrected:
            return result, None, raw_pose
        return result, self._lift(result.grasp, frame, mask), raw_pose

    def _finish(self, outcome) -> Status:
        result, pose, raw_pose = outcome
        # Different candidates often correct to the same centroid (or lift to one whole-box grasp): after that
        # grasp failed, the network's own grasp gets its chance.
        executed = executed_grasp(result.grasp, pose)
        repeated = pose is not None and repeats(executed, list(self.get_input("failed_grasps")))
        reason = CycleReason.REPEATS_FAILED_GRASP if repeated else result.reason
        self.report(correction=reason, raw_grasp=grasp_record(self._raw, raw_pose))
        if pose is None or repeated:
            return self.fail(reason or CycleReason.CORRECTION_DEGENERATE, f"grasp correction not applied: {reason}")
        self.report(corrected_grasp=grasp_record(result.grasp, pose))
        self._write(executed, pose)
        return Status.SUCCESS


class UseRawGrasp(_PoseStage):
    """The candidate uncorrected, lifted to a base-frame pose."""

    STAGE = "raw_pose"
    INPUT_PORTS = _INPUTS
    OUTPUT_PORTS = _OUTPUTS

    def _pose(self, raw: Grasp2D, frame: RGBDFrame, mask: TargetMask):
        return self._lift(raw, frame, mask)

    def _finish(self, pose: GraspPose) -> Status:
        self.report(raw_grasp=grasp_record(self._raw, pose), corrected_grasp=None)
        self._write(executed_grasp(self._raw, pose), pose)
        return Status.SUCCESS

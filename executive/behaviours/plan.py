"""Plan: grasp pose -> pick-and-place plan (IK + Ruckig) in the worker; NextCandidate: its recovery when IK fails."""
from __future__ import annotations

from py_trees.common import Status
from py_trees.ports import PortInformation

from executive.behaviours.base import NO_REASON, StageBehaviour
from executive.errors import CycleReason
from motion.planning import PickPlacePlan
from perception.types import GraspPose


class Plan(StageBehaviour):
    """Plans pick, lift and place from the arm's current joints; fails with the planner's reason
    (``unreachable``, ``no_convergence``, ``joint_limits`` ...)."""

    STAGE = "plan"
    INPUT_PORTS = {"grasp_pose": PortInformation(GraspPose)}
    OUTPUT_PORTS = {"plan": PortInformation(PickPlacePlan, description="pick / lift / place steps")}

    def initialise(self) -> None:
        pose = self.get_input("grasp_pose")
        q_start = self.stack.robot.arm.joint_positions()
        place = None
        if pose.target_center is not None:
            # The tool keeps its yaw from grasp to place, so the object's centre stays at this offset from it.
            place = self.stack.planner.config.place.copy()
            place[:2] -= pose.target_center[:2] - pose.position[:2]
        self.start_work(self.stack.planner.plan, q_start, pose.T_base_grasp, pose.opening, place)

    def update(self) -> Status:
        status, plan = self.poll_work()
        if status != Status.SUCCESS:
            return status
        self._set_output("plan", plan)
        return Status.SUCCESS


class NextCandidate(StageBehaviour):
    """Moves to the next grasp candidate; when none is left it fails, keeping the reason that exhausted them."""

    STAGE = "next_candidate"
    INPUT_PORTS = {"candidates": PortInformation(list), "index": PortInformation(int),
                   "cause": PortInformation(str, required=False, description="the reason the last candidate failed")}
    OUTPUT_PORTS = {"next_index": PortInformation(int)}

    def update(self) -> Status:
        index = self.get_input("index") + 1
        candidates = self.get_input("candidates")
        if index >= len(candidates):
            cause = self.get_input("cause", default=NO_REASON)
            return self.fail(cause or CycleReason.CANDIDATES_EXHAUSTED, f"all {len(candidates)} grasp candidates failed ({cause})")
        self._set_output("next_index", index)
        return Status.SUCCESS

"""The grasp tree's leaves and control nodes, one module per stage.

``REGISTRY`` maps each tree-file tag of the project's own nodes to its class
(what the TreeNodesModel lists); the tree loader hands it to py_trees' XML
parser together with ``standard.STANDARD_NODES``, BehaviorTree.CPP's control
nodes.
"""
from executive.behaviours.await_instruction import AwaitInstruction, UntilCancelled
from executive.behaviours.control import BoundedRetry, RecoveryNode
from executive.behaviours.correct_pose import CorrectPose, UseRawGrasp
from executive.behaviours.execute import Execute
from executive.behaviours.grasp_verify import GraspVerify
from executive.behaviours.perceive import Perceive
from executive.behaviours.plan import NextCandidate, Plan
from executive.behaviours.recovery import GoHome, OpenGripper, Retreat
from executive.behaviours.report import ReportResult
from executive.behaviours.select_target import SelectTarget

REGISTRY = {
    cls.__name__: cls
    for cls in (
        AwaitInstruction,
        UntilCancelled,
        Perceive,
        SelectTarget,
        CorrectPose,
        UseRawGrasp,
        Plan,
        NextCandidate,
        Execute,
        GraspVerify,
        OpenGripper,
        Retreat,
        GoHome,
        ReportResult,
        RecoveryNode,
        BoundedRetry,
    )
}

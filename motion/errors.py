"""The error motion raises when it cannot produce a safe motion, and the registry of its reason codes."""
from __future__ import annotations

from hardware.errors import CodedError, ReasonCode


class PlanningReason(ReasonCode):
    """Why no safe motion could be planned, or a planned one did not run to its end (motion.execution)."""

    UNREACHABLE = "unreachable", "the target lies beyond the arm's reach"
    NO_CONVERGENCE = "no_convergence", "inverse kinematics found no solution from any seed"
    JOINT_LIMITS = "joint_limits", "a solution exists only outside the joint limits, or a sample leaves them"
    VELOCITY_LIMITS = "velocity_limits", "a trajectory sample exceeds a joint velocity limit"
    TABLE_CLEARANCE = "table_clearance", "a fingertip, the wrist or the tool centre would come too close to the table"
    PATH_DEVIATION = "path_deviation", "a straight-line segment cannot be followed (the IK jumps between branches)"
    TRAJECTORY_FAILED = "trajectory_failed", "Ruckig could not time-parametrise a segment"
    BAD_INPUT = "bad_input", "a pose, configuration or option is malformed"
    BAD_CONFIG = "bad_config", "the planner's settings in jaco2.toml are malformed"
    MOTION_TIMEOUT = "motion_timeout", "a trajectory ran well past its duration"
    MOTION_IDLE = "motion_idle", "the arm reports no trajectory while one should run"


class PlanningError(CodedError):
    """Motion planning failed, or a planned motion did not run to its end."""

    REASONS = PlanningReason

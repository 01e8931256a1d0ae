"""The error motion raises when it cannot produce a safe motion.

Reason codes (snake_case, for the tree and the events):

- ``unreachable``: the target lies beyond the arm's reach sphere.
- ``no_convergence``: inverse kinematics found no solution from any seed.
- ``joint_limits``: a solution exists only outside the joint limits, or a
  trajectory sample leaves the position limits.
- ``velocity_limits``: a trajectory sample exceeds a joint velocity limit.
- ``table_clearance``: a fingertip, the wrist or the tool centre point would
  come closer to the table than the clearance margin.
- ``path_deviation``: a straight-line segment cannot be followed (the dense
  inverse kinematics jumps between solution branches).
- ``bad_input``: a pose, configuration or option is malformed.
- ``trajectory_failed``: Ruckig could not time-parametrise a segment.
"""


class PlanningError(Exception):
    """Motion planning failed; ``reason`` is a snake_case code, the message one actionable line."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason

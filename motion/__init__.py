"""Motion for the Jaco2 j2s6s200: Pinocchio kinematics (``kinematics``), Ruckig trajectories
(``trajectory``), grasp-pose-to-pick-and-place planning with checks (``planning``), figures (``bench``).

A plain library: no py_trees, no executive imports. Failures raise ``motion.errors.PlanningError``.
"""

"""One module per ``executive`` sub-command.

Each module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int`` (the exit code). Heavy imports (torch, pybullet) happen
inside ``run`` so that ``executive --help`` stays instant.
"""

# Order in which the sub-commands appear in ``executive --help``.
COMMAND_MODULES = (
    "run",
    "show",
    "scene",
    "bench",
    "eval",
    "evaluate_grasps",
    "train_grasp_net",
    "train_detector",
    "train_shapes",
    "prune_detector",
)

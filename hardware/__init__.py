"""Robot hardware: the Arm / Gripper / Camera interfaces and their adapters.

``hardware.types`` holds the small data types every robot speaks (SI units),
``hardware.interfaces`` the protocols, ``hardware.robot_description`` the one
source of truth for the Jaco2's parameters (URDF + ``jaco2.toml``), and
``hardware.sim`` the pybullet workcell.
"""

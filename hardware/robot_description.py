"""The Jaco2 workcell's parameters: the example-robot-data URDF plus ``jaco2.toml``.

Planning and simulation read the robot only through here, so the two can never
disagree about joints, limits, the tool centre point or the camera.
"""
from __future__ import annotations

import importlib.metadata
import re
import tomllib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from hardware.errors import HardwareError, HardwareReason

CONFIG_FILE = Path(__file__).with_name("jaco2.toml")


@dataclass(frozen=True)
class RobotDescription:
    """Typed view of ``jaco2.toml`` with the URDF located in the installed package."""

    urdf_path: Path
    package_root: Path  # folder that ``package://example-robot-data/`` stands for
    base_link: str
    end_effector_frame: str
    arm_joints: tuple[str, ...]
    finger_joints: tuple[str, ...]
    finger_tip_joints: tuple[str, ...]
    home: np.ndarray
    max_velocity: np.ndarray
    max_acceleration: np.ndarray
    max_jerk: np.ndarray
    tcp_offset: float
    config: dict

    @property
    def T_end_effector_tcp(self) -> np.ndarray:
        """Pose of the tool centre point in the end-effector frame (along its +x approach axis)."""
        T = np.eye(4)
        T[0, 3] = self.tcp_offset
        return T

    def urdf_text(self, movable_fingers: bool = False) -> str:
        """The URDF with ``package://`` mesh paths made absolute.

        With ``movable_fingers`` the finger joints, marked ``fixed`` in the
        package although their limits are given, become ``revolute``.
        """
        text = self.urdf_path.read_text()
        text = text.replace("package://example-robot-data/", str(self.package_root) + "/")
        if movable_fingers:
            for joint in self.finger_joints + self.finger_tip_joints:
                text, n = re.subn(rf'(<joint name="{joint}" type=")fixed(")', r"\1revolute\2", text)
                if n != 1:
                    raise HardwareError(HardwareReason.BAD_URDF, f"{self.urdf_path}: finger joint {joint} not found as a fixed joint")
        return text


def _package_root() -> Path:
    try:
        dist = importlib.metadata.distribution("example-robot-data")
    except importlib.metadata.PackageNotFoundError as exc:
        raise HardwareError(HardwareReason.BAD_URDF, "example-robot-data is not installed: pip install example-robot-data") from exc
    root = Path(dist.locate_file("cmeel.prefix/share/example-robot-data"))
    if not root.is_dir():
        raise HardwareError(HardwareReason.BAD_URDF, f"example-robot-data has no robot folder at {root}: reinstall the package")
    return root


@lru_cache(maxsize=None)
def load_description(config_file: Path = CONFIG_FILE) -> RobotDescription:
    """Read the robot config and locate its URDF; raise HardwareError with one clear line if either is missing."""
    try:
        cfg = tomllib.loads(Path(config_file).read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise HardwareError(HardwareReason.BAD_CONFIG, f"{config_file}: cannot read robot config ({exc})") from exc
    root = _package_root()
    robot = cfg["robot"]
    urdf = root / robot["urdf"]
    if not urdf.is_file():
        raise HardwareError(HardwareReason.BAD_URDF, f"{urdf}: URDF not found in example-robot-data")
    return RobotDescription(
        urdf_path=urdf,
        package_root=root,
        base_link=robot["base_link"],
        end_effector_frame=robot["end_effector_frame"],
        arm_joints=tuple(robot["arm_joints"]),
        finger_joints=tuple(robot["finger_joints"]),
        finger_tip_joints=tuple(robot["finger_tip_joints"]),
        home=np.array(robot["home"], dtype=float),
        max_velocity=np.array(robot["max_velocity"], dtype=float),
        max_acceleration=np.array(robot["max_acceleration"], dtype=float),
        max_jerk=np.array(robot["max_jerk"], dtype=float),
        tcp_offset=float(cfg["tcp"]["offset_along_approach"]),
        config=cfg,
    )


def opening_from_finger_angle(angle: float | np.ndarray) -> float | np.ndarray:
    """Fingertip opening (m) for a proximal finger angle (rad), from the measured table."""
    g = load_description().config["gripper"]
    return np.interp(angle, g["finger_angle"], g["opening"])


def finger_angle_from_opening(opening: float | np.ndarray) -> float | np.ndarray:
    """Inverse of :func:`opening_from_finger_angle` (the table is monotonic)."""
    g = load_description().config["gripper"]
    return np.interp(opening, g["opening"][::-1], g["finger_angle"][::-1])

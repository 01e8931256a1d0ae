"""Data types shared by every robot adapter. Units: metres, radians, seconds."""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from hardware.errors import HardwareReason


@dataclass(frozen=True)
class RGBDFrame:
    """One camera frame.

    rgb: HxWx3 uint8; depth: HxW float32 metres along the optical axis (0 or NaN
    where the sensor has no reading); K: 3x3 intrinsics; T_base_camera: 4x4 pose
    of the camera (OpenCV optical frame: x right, y down, z forward) in the robot
    base frame; stamp: seconds on the robot's clock.
    """

    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    T_base_camera: np.ndarray
    stamp: float

    @property
    def height(self) -> int:
        return int(self.rgb.shape[0])

    @property
    def width(self) -> int:
        return int(self.rgb.shape[1])


@dataclass(frozen=True)
class JointLimits:
    """Per-joint position (rad) and velocity (rad/s) limits, in joint order."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray


@dataclass(frozen=True)
class JointTrajectory:
    """A time-sampled joint trajectory: ``positions[i]`` is to be reached at ``times[i]``.

    times: (N,) seconds from the start, strictly increasing, times[0] == 0;
    positions: (N, dof) rad; velocities: (N, dof) rad/s or None.
    """

    joint_names: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None = None

    @property
    def duration(self) -> float:
        return float(self.times[-1]) if len(self.times) else 0.0

    def sample(self, t: float) -> np.ndarray:
        """Positions at time t (linear interpolation, clamped to the ends)."""
        return np.array([np.interp(t, self.times, self.positions[:, j]) for j in range(self.positions.shape[1])])


class MotionState(str, Enum):
    IDLE = "idle"
    MOVING = "moving"
    SUCCEEDED = "succeeded"
    STOPPED = "stopped"
    FAULT = "fault"


@dataclass(frozen=True)
class MotionStatus:
    """Where the arm's current (or last) trajectory stands."""

    state: MotionState
    elapsed: float = 0.0
    max_tracking_error: float = 0.0  # rad, largest |commanded - measured| so far
    reason: HardwareReason | None = None  # why it stopped short (FAULT, STOPPED); None while moving or on success
    detail: str = ""  # one line for people, e.g. "0.21 rad behind the trajectory (blocked or collided)"


@dataclass(frozen=True)
class GripperStatus:
    opening: float  # m between the fingertips
    moving: bool
    holds_object: bool
    reason: HardwareReason | None = None  # why it holds nothing (closed_empty, connection_lost, timeout)
    detail: str = ""

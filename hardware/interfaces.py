"""The interfaces the executive uses for every robot, simulated or real.

Commands never block: ``Arm.execute`` and the gripper commands start motion and
return; progress is polled with ``status()``. Time moves through
``Robot.advance(dt)``: the simulation steps its physics there (lockstep with the
tree's ticks), a real robot lets the wall clock run.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from hardware.types import GripperStatus, JointLimits, JointTrajectory, MotionStatus, RGBDFrame


@runtime_checkable
class Arm(Protocol):
    joint_names: tuple[str, ...]
    limits: JointLimits

    def joint_positions(self) -> np.ndarray:
        """Measured joint positions (rad), in ``joint_names`` order."""

    def execute(self, trajectory: JointTrajectory) -> None:
        """Start following ``trajectory``; raise HardwareError (nothing moves) if it is invalid."""

    def status(self) -> MotionStatus:
        """State of the current or last trajectory."""

    def stop(self) -> None:
        """Halt at once (within one control step) and hold the current position."""


@runtime_checkable
class Gripper(Protocol):
    max_opening: float  # m

    def open(self, width: float | None = None) -> None:
        """Open to ``width`` metres between the fingertips (fully when None)."""

    def close(self, force: float | None = None) -> None:
        """Close until contact, limiting the grip force (N; adapter default when None)."""

    def status(self) -> GripperStatus:
        """Opening, whether the fingers still move, and whether they hold an object."""


@runtime_checkable
class Camera(Protocol):
    def capture(self) -> RGBDFrame | None:
        """The latest frame, or None when the sensor has none to give."""


@dataclass
class Robot:
    """What the executive drives: an arm, its gripper, a camera and a clock.

    ``now()`` is the robot's time in seconds; ``advance(dt)`` lets ``dt`` seconds
    of robot time pass (physics steps in simulation, nothing on a real robot).
    ``shutdown()`` releases the connection.
    """

    arm: Arm
    gripper: Gripper
    camera: Camera
    now: Callable[[], float]
    advance: Callable[[float], None]
    shutdown: Callable[[], None]
    name: str = "robot"

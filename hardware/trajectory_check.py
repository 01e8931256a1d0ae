"""The checks every arm adapter runs on a trajectory before anything moves.

``checked_trajectory`` refuses (HardwareError, one line, nothing sent) a
trajectory whose joints, shapes, numbers, times, positions or speeds do not fit
the arm; where it starts relative to the measured position is the adapter's
own check, since only the adapter knows how it unwraps continuous joints.
"""
from __future__ import annotations

import numpy as np

from hardware.errors import HardwareError, HardwareReason
from hardware.types import JointLimits, JointTrajectory

LIMIT_EPS = 1e-9


def refuse(reason: str, message: str):
    raise HardwareError(reason, f"trajectory refused: {message}")


def checked_trajectory(trajectory: JointTrajectory, joint_names: tuple[str, ...], limits: JointLimits,
                       velocity_tolerance: float, min_samples: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(times, positions, velocities or None) as float arrays, once every check passed.

    ``velocity_tolerance`` is the factor over the joint speed limits that sampled motion may imply
    (chords between samples round up the planner's smooth profile).
    """
    dof = len(joint_names)
    names = tuple(trajectory.joint_names)
    if len(names) != dof:
        refuse(HardwareReason.BAD_TRAJECTORY, f"{len(names)} joint names given, the arm has {dof}: {', '.join(joint_names)}")
    if names != tuple(joint_names):
        refuse(HardwareReason.BAD_TRAJECTORY, f"joint names {list(names)} do not match the arm's {list(joint_names)} (same order)")
    times = np.asarray(trajectory.times, dtype=float)
    positions = np.asarray(trajectory.positions, dtype=float)
    if times.ndim != 1 or len(times) < min_samples:
        refuse(HardwareReason.BAD_TRAJECTORY, f"times must be a 1-D array of at least {min_samples} sample(s), in seconds")
    if positions.shape != (len(times), dof):
        refuse(HardwareReason.BAD_TRAJECTORY, f"positions have shape {positions.shape}, expected ({len(times)}, {dof}) (one row per time)")
    if not (np.all(np.isfinite(times)) and np.all(np.isfinite(positions))):
        refuse(HardwareReason.BAD_TRAJECTORY, "times or positions contain NaN or infinity")
    if abs(times[0]) > LIMIT_EPS or np.any(np.diff(times) <= 0.0):
        refuse(HardwareReason.BAD_TRAJECTORY, "times must start at 0 and increase strictly")
    velocities = None
    if trajectory.velocities is not None:
        velocities = np.asarray(trajectory.velocities, dtype=float)
        if velocities.shape != positions.shape or not np.all(np.isfinite(velocities)):
            refuse(HardwareReason.BAD_TRAJECTORY, f"velocities must be finite with shape {positions.shape}")
    outside = (positions < limits.lower - LIMIT_EPS) | (positions > limits.upper + LIMIT_EPS)
    if np.any(outside):
        i, j = np.argwhere(outside)[0]
        refuse(HardwareReason.JOINT_LIMITS, f"{joint_names[j]} = {positions[i, j]:.4f} rad at t = {times[i]:.3f} s "
                               f"is outside its limits [{limits.lower[j]:.4f}, {limits.upper[j]:.4f}] rad")
    speed = np.vstack([np.abs(np.diff(positions, axis=0)) / np.diff(times)[:, None], np.zeros((1, dof))])
    if velocities is not None:
        speed = np.maximum(speed, np.abs(velocities))
    too_fast = speed > limits.velocity * velocity_tolerance + 1e-6
    if np.any(too_fast):
        i, j = np.argwhere(too_fast)[0]
        refuse(HardwareReason.VELOCITY_LIMITS, f"{joint_names[j]} moves at {speed[i, j]:.3f} rad/s near t = {times[i]:.3f} s, "
                                  f"its limit is {limits.velocity[j]:.3f} rad/s")
    return times, positions, velocities

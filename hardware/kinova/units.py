"""Unit conversions at the kinova-ros boundary: the driver speaks degrees and finger units, the project SI.

Joint angles: the driver's ``out/joint_angles`` and its joint-angle goals are
in degrees; its ``out/joint_state`` and ``follow_joint_trajectory`` are in
radians (same zero as the URDF). Fingers: driver units 0 (open) to 6800
(closed), with the proximal finger angle = units * 80 / 6800 degrees.

The opening between the fingertips is a non-linear function of the finger
angle. The one table of it is ``[gripper] finger_angle`` / ``opening`` in
``hardware/jaco2.toml`` (measured on the URDF's finger geometry, shared with
the simulation); this module only chains the linear units <-> angle step in
front of it, so the real gripper and the simulated one read the same table.
"""
from __future__ import annotations

import math

import numpy as np

from hardware.robot_description import finger_angle_from_opening, load_description, opening_from_finger_angle

FINGER_UNITS_FULL = 6800.0  # driver units at the end of the finger's travel
FINGER_DEGREES_FULL = 80.0  # proximal finger angle at FINGER_UNITS_FULL


def radians_from_degrees(degrees):
    return np.radians(np.asarray(degrees, dtype=float))


def degrees_from_radians(radians):
    return np.degrees(np.asarray(radians, dtype=float))


def finger_angle_from_units(units):
    """Proximal finger angle (rad) of a driver finger position (units)."""
    return np.radians(np.asarray(units, dtype=float) * FINGER_DEGREES_FULL / FINGER_UNITS_FULL)


def finger_units_from_angle(angle):
    """Driver finger position (units) of a proximal finger angle (rad), clipped to the finger's travel."""
    units = np.degrees(np.asarray(angle, dtype=float)) * FINGER_UNITS_FULL / FINGER_DEGREES_FULL
    return np.clip(units, 0.0, FINGER_UNITS_FULL)


def opening_from_finger_units(units):
    """Fingertip opening (m) of a driver finger position (units), through the jaco2.toml table."""
    return opening_from_finger_angle(finger_angle_from_units(units))


def finger_units_from_opening(opening):
    """Driver finger position (units) that opens the fingertips ``opening`` m (clipped to the table's range)."""
    return finger_units_from_angle(finger_angle_from_opening(opening))


def closed_finger_units() -> float:
    """Units where the fingertips meet (the table's ``closed_angle``): the target of a close command."""
    return float(finger_units_from_angle(float(load_description().config["gripper"]["closed_angle"])))


def ros_duration(seconds: float) -> dict:
    """A ROS 1 duration / time message ({secs, nsecs}) of ``seconds``."""
    secs = math.floor(seconds)
    nsecs = int(round((seconds - secs) * 1e9))
    if nsecs >= 1_000_000_000:
        secs, nsecs = secs + 1, nsecs - 1_000_000_000
    return {"secs": int(secs), "nsecs": nsecs}


def seconds_from_ros(stamp: dict) -> float:
    """Seconds of a ROS 1 ({secs, nsecs}) or ROS 2 ({sec, nanosec}) time or duration message."""
    if "secs" in stamp:
        return float(stamp["secs"]) + float(stamp.get("nsecs", 0)) * 1e-9
    return float(stamp.get("sec", 0)) + float(stamp.get("nanosec", 0)) * 1e-9

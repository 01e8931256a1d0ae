"""Errors raised by robot adapters, and the registry of their reason codes.

``ReasonCode`` is the base of every package's registry (hardware here, motion, perception and the
executive each beside their errors): a snake_case string that events and tree files carry, with one line
of meaning. Every raise and every status names a member, so a misspelt code fails where it is written,
and the tree loader refuses a ``recover_on`` / ``give_up_on`` code that no registry holds.
"""
from __future__ import annotations

from enum import StrEnum


class ReasonCode(StrEnum):
    """A reason code: the string is the code, ``meaning`` says when it happens."""

    def __new__(cls, code: str, meaning: str):
        member = str.__new__(cls, code)
        member._value_ = code
        member.meaning = meaning
        return member


class HardwareReason(ReasonCode):
    """Why a robot adapter refused a command, or why a motion or the gripper ended as it did."""

    BAD_TRAJECTORY = "bad_trajectory", "a trajectory was refused before anything moved (shape, names, times, values)"
    JOINT_LIMITS = "joint_limits", "a trajectory sample leaves the URDF's joint position limits"
    VELOCITY_LIMITS = "velocity_limits", "a trajectory sample exceeds a joint speed limit of jaco2.toml"
    START_MISMATCH = "start_mismatch", "a trajectory does not start at the measured joint positions"
    TRACKING_ERROR = "tracking_error", "the arm fell behind its trajectory (blocked or collided)"
    STOPPED = "stopped", "the motion was halted by a stop"
    GOAL_REJECTED = "goal_rejected", "the driver's action server rejected the trajectory"
    DRIVER_ERROR = "driver_error", "the driver aborted or ended the motion on its own"
    NOT_ARRIVED = "not_arrived", "the driver reported success, but the measured joints are short of the trajectory's end"
    TIMEOUT = "timeout", "the driver did not answer, fell silent, or the motion overran"
    CONNECTION_LOST = "connection_lost", "the connection to the robot dropped"
    CLOSED_EMPTY = "closed_empty", "the fingers closed on nothing"
    BAD_CONFIG = "bad_config", "the robot config file is missing or malformed"
    BAD_URDF = "bad_urdf", "the robot or an object URDF is missing or malformed"
    BAD_IMAGE = "bad_image", "a camera message could not be decoded"
    BAD_CALIBRATION = "bad_calibration", "the hand-eye calibration file is missing or malformed"
    BAD_URL = "bad_url", "the rosbridge address is not ws://HOST:PORT"
    BRIDGE_UNREACHABLE = "bridge_unreachable", "nothing answers at the rosbridge address"
    DRIVER_UNAVAILABLE = "driver_unavailable", "rosbridge answers, but the driver, its actions or the camera are silent"


class CodedError(Exception):
    """An error with a reason code of its package's registry (``REASONS``) and one line a user can act on."""

    REASONS: type[ReasonCode]

    def __init__(self, reason: ReasonCode | str, message: str):
        super().__init__(message)
        self.reason = self.REASONS(reason)  # ValueError for a code the registry does not hold


class HardwareError(CodedError):
    """A robot adapter refused a command or faulted."""

    REASONS = HardwareReason


class SceneError(ValueError):
    """A scene name or scene file could not be turned into a scene."""

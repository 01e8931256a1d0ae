"""User-facing errors and the executive's reason codes, and the one line a bug is reported in.

Two registries: ``CycleReason`` holds why one of the executive's own leaves failed (it reaches the
``reason`` of a result, like the codes of hardware, motion and perception); ``Rejection`` holds why an
instruction line or a connection was refused (the ``reason`` of an ack). ``tree_reasons()`` is every code
a tree file may name in ``recover_on`` / ``give_up_on``.
"""
from __future__ import annotations

import traceback
from functools import cache
from pathlib import Path

from hardware.errors import HardwareReason, ReasonCode
from motion.errors import PlanningReason
from perception.errors import PerceptionReason


class UserError(Exception):
    """Bad input from the user (a file, an argument, an instruction). The CLI prints it and exits 2."""


class CycleReason(ReasonCode):
    """Why a leaf of the executive's own failed, or why a cycle ended without running to its end."""

    NO_FRAME = "no_frame", "the camera gave no frame"
    CANDIDATES_EXHAUSTED = "candidates_exhausted", "every grasp candidate of the target was tried"
    CORRECTION_DEGENERATE = "correction_degenerate", "the correction could not be applied (the raw grasp follows)"
    REPEATS_FAILED_GRASP = "repeats_failed_grasp", "the corrected grasp is one that already failed in this cycle"
    BAD_PHASE = "bad_phase", "an Execute node names a phase other than pick, lift or place"
    EMPTY_PHASE = "empty_phase", "the plan has no step of the phase an Execute node runs"
    GRIPPER_UNSETTLED = "gripper_unsettled", "the fingers kept moving after the lift"
    EMPTY_GRASP = "empty_grasp", "the fingers closed on nothing"
    GRASP_SLIPPED = "grasp_slipped", "the lifted object was not held"
    CANCELLED = "cancelled", "the instruction was cancelled"
    STOPPED = "stopped", "the instruction was withdrawn by stop"
    INTERRUPTED = "interrupted", "the executive was interrupted (Ctrl-C, SIGTERM)"
    INTERNAL_ERROR = "internal_error", "a bug: an unexpected exception, reported in one line"
    FAILED = "failed", "the cycle failed without a leaf naming why"


class Rejection(ReasonCode):
    """Why an instruction line, or a connection, was refused."""

    MALFORMED = "malformed", "the line is not an instruction"
    LINE_TOO_LONG = "line_too_long", "the line is longer than 1024 bytes"
    OUTSIDE_IMAGE = "outside_image", "a click outside the camera image"
    UNKNOWN_CATEGORY = "unknown_category", "a category the detector does not know"
    OUT_OF_RANGE = "out_of_range", "a number outside its range"
    DETECTOR_UNAVAILABLE = "detector_unavailable", "category grasps need the detector, whose weights did not load"
    NOTHING_TO_CANCEL = "nothing_to_cancel", "cancel with no cycle running or queued"
    UNKNOWN_ID = "unknown_id", "cancel of an id that is neither running nor queued"
    ALREADY_RECEIVES_EVENTS = "already_receives_events", "subscribe on a channel that gets every event"
    AFTER_QUIT = "after_quit", "a line after quit"
    INCOMPLETE_LINE = "incomplete_line", "the connection closed before the line's newline arrived"
    INTERNAL_ERROR = "internal_error", "a bug while handling the line, reported in one line"
    UNAUTHORIZED = "unauthorized", "a TCP client's first line is not auth with the right token"
    AUTH_TIMEOUT = "auth_timeout", "a TCP client sent no auth line in time"
    TOO_MANY_CLIENTS = "too_many_clients", "the executive serves --max-clients connections already"
    IDLE_TIMEOUT = "idle_timeout", "nothing sent or received for --idle-timeout seconds"


REGISTRIES: dict[str, type[ReasonCode]] = {
    "hardware": HardwareReason, "motion": PlanningReason, "perception": PerceptionReason, "executive": CycleReason,
}


@cache
def tree_reasons() -> dict[str, ReasonCode]:
    """Every code a failure in the tree can carry, by its string (what ``recover_on`` / ``give_up_on`` name)."""
    return {member.value: member for registry in REGISTRIES.values() for member in registry}


def bug_line(exc: BaseException) -> str:
    """An unexpected exception in one line, with the place it was raised, for stderr and the event that reports it.

    The executive keeps running after a bug in one stage or one line, so a screenful of traceback per
    occurrence would bury what the user needs; the file and line say where to look.
    """
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    message = " ".join(str(exc).split())[:200]
    return f"{type(exc).__name__}: {message}{where}"

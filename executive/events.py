"""Events: one JSON object per line, for the event log and for each client's replies.

Kinds (field ``event``):

- ``ack``: one per instruction; ``accepted`` true with ``id`` (and ``op``, the
  arguments, ``queued`` = cycles ahead of it), or false with ``reason`` and
  ``message``. A ``status`` ack carries ``state``.
- ``cycle``: an instruction's cycle started (``id``, the instruction).
- ``attempt``: the cycle's bounded retry starts attempt ``attempt`` (1, 2, ...).
- ``stage``: a stage leaf started (``status`` "running") or ended ("success",
  "failure", or "invalid" when pre-empted), with the instruction ``id``, the
  ``stage`` (leaf name in the tree), ``kind``, ``duration_ms`` (wall clock),
  ``robot_s`` (robot clock), on failure its ``reason`` code and ``message``,
  and what the leaf reports for the result (CorrectPose and RawGrasp:
  ``raw_grasp``, ``corrected_grasp``, ``correction``; SelectTarget: ``target``, the mask's
  ``outline`` in pixels and, in category mode, the ``detection`` whose box prompted it, for the console).
- ``connection`` (TCP only, never logged): the server refused or closed the connection, with ``reason``.
- ``result``: one per accepted grasp instruction, assembled from the events above
  (executive.results): ``success``, ``reason``,
  ``attempts``, ``raw_grasp`` / ``corrected_grasp`` (pixels and base frame),
  ``corrections`` (the correction's reason code for each grasp candidate it was given, over all attempts),
  ``timings_ms`` (wall-clock ms per stage, summed over retries).

Every event carries ``t``, the robot clock in seconds. The log goes to stdout
or ``--events FILE``; acks and results also go back to the channel that sent
the instruction, and TCP clients and console pages that sent ``subscribe`` get every event.
"""
from __future__ import annotations

import json
import math
import threading
from pathlib import Path
from typing import Callable, TextIO

import numpy as np

from perception.types import Grasp2D, GraspPose, executed_grasp


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        value = float(value)
        return round(value, 6) if math.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def encode(event: dict) -> str:
    return json.dumps(_jsonable(event), separators=(",", ":"))


def grasp_record(grasp: Grasp2D | None, pose: GraspPose | None) -> dict | None:
    """A grasp in pixels and, when lifted, in the robot base frame. The pixels are those of the grasp the pose
    was lifted from when the lift replaced ``grasp`` (an open box's or a plate's whole-box grasp)."""
    if grasp is None:
        return None
    grasp = executed_grasp(grasp, pose)
    record = {
        "pixels": {
            "u": grasp.center[0],
            "v": grasp.center[1],
            "angle": grasp.angle,
            "width": grasp.width,
            "quality": grasp.quality,
        }
    }
    if pose is not None:
        x, y, z = pose.position
        record["base"] = {"x": x, "y": y, "z": z, "yaw": pose.yaw, "opening": pose.opening}
    return record


class TextSink:
    """Writes events as JSON lines to a text stream (flushed per line, safe across threads)."""

    def __init__(self, stream: TextIO, close: bool = False):
        self._stream = stream
        self._close = close
        self._lock = threading.Lock()

    @classmethod
    def to_file(cls, path: Path) -> "TextSink":
        path.parent.mkdir(parents=True, exist_ok=True)
        return cls(open(path, "w", encoding="utf-8"), close=True)

    def __call__(self, event: dict) -> None:
        line = encode(event)
        with self._lock:
            self._stream.write(line + "\n")
            self._stream.flush()

    def close(self) -> None:
        if self._close:
            self._stream.close()


class EventLog:
    """Routes events: all of them to the log sinks and subscribers, replies to their origin.

    ``clock`` is the robot clock stamped on each event. ``replies`` maps a
    client name to the function sending to that client; an event with
    ``to=client`` also goes there unless that client already receives the log.
    """

    def __init__(self, clock: Callable[[], float] = lambda: 0.0):
        self.clock = clock
        self.log_sinks: list[Callable[[dict], None]] = []
        self.replies: dict[str, Callable[[dict], None]] = {}
        self.subscribers: dict[str, Callable[[dict], None]] = {}
        self.listeners: list[Callable[[dict], None]] = []  # in-process observers (tests, bench)

    def emit(self, event_kind: str, to: str | None = None, **fields) -> dict:
        event = {"event": event_kind, "t": round(self.clock(), 4), **fields}
        for sink in self.log_sinks:
            sink(event)
        for listener in self.listeners:
            listener(event)
        delivered = set()
        for name, send in list(self.subscribers.items()):
            send(event)
            delivered.add(name)
        if to is not None and to not in delivered and to in self.replies:
            self.replies[to](event)
        return event

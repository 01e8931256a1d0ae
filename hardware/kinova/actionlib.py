"""A ROS 1 actionlib client over rosbridge topics (``<ns>/goal``, ``cancel``, ``status``, ``result``).

The kinova-ros action servers (``follow_joint_trajectory``,
``fingers_action/finger_positions``) are ROS 1 actionlib servers; over
rosbridge their protocol is five plain topics. This client is non-blocking:
``send_goal`` publishes and returns a :class:`GoalHandle` whose state the
subscriptions update; callers poll it and own their timeouts. An action server
publishes its status list a few times a second even when idle, which tells
whether the server is alive at all (``last_status``).
"""
from __future__ import annotations

import itertools
import os
import threading
import time

from hardware.kinova.bridge import Bridge
from hardware.kinova.units import ros_duration

PENDING, ACTIVE, PREEMPTED, SUCCEEDED, ABORTED, REJECTED, PREEMPTING, RECALLING, RECALLED, LOST = range(10)
TERMINAL = {PREEMPTED, SUCCEEDED, ABORTED, REJECTED, RECALLED, LOST}
STATE_NAMES = ("pending", "active", "preempted", "succeeded", "aborted", "rejected", "preempting", "recalling",
               "recalled", "lost")


class GoalHandle:
    """One goal: its actionlib ``state`` (None until the server mentions it), the server's ``text``, the ``result``."""

    def __init__(self, goal_id: str):
        self.goal_id = goal_id
        self.sent_at = time.monotonic()
        self.state: int | None = None
        self.text = ""
        self.result: dict | None = None
        self.ended_at: float | None = None  # monotonic arrival of the terminal state

    def update(self, state: int, text: str) -> None:
        self.state, self.text = state, text or self.text
        if state in TERMINAL and self.ended_at is None:
            self.ended_at = time.monotonic()

    @property
    def done(self) -> bool:
        return self.state in TERMINAL

    @property
    def state_name(self) -> str:
        return "unknown" if self.state is None else STATE_NAMES[self.state] if 0 <= self.state < len(STATE_NAMES) else str(self.state)


class ActionClient:
    """Client of the actionlib server at ``namespace`` with action type ``package/NameAction``."""

    _client_ids = itertools.count(1)

    def __init__(self, bridge: Bridge, namespace: str, action_type: str):
        self.bridge = bridge
        self.namespace = namespace.rstrip("/")
        self.action_type = action_type
        self._lock = threading.Lock()
        self._goals: dict[str, GoalHandle] = {}
        self._counter = itertools.count(1)
        self._prefix = f"grasp_executive_{os.getpid()}_{next(self._client_ids)}"
        self.last_status: float | None = None  # monotonic time of the latest status list
        bridge.subscribe(f"{self.namespace}/status", "actionlib_msgs/GoalStatusArray", self._status)
        bridge.subscribe(f"{self.namespace}/result", f"{action_type}Result", self._result)

    def _status(self, msg: dict) -> None:
        with self._lock:
            self.last_status = time.monotonic()
            for entry in msg.get("status_list", []):
                goal = self._goals.get(entry.get("goal_id", {}).get("id", ""))
                if goal is not None and not goal.done:
                    goal.update(int(entry.get("status", PENDING)), str(entry.get("text", "")))

    def _result(self, msg: dict) -> None:
        status = msg.get("status", {})
        with self._lock:
            goal = self._goals.get(status.get("goal_id", {}).get("id", ""))
            if goal is not None:
                goal.update(int(status.get("status", LOST)), str(status.get("text", "")))
                goal.result = msg.get("result", {})

    def send_goal(self, goal: dict) -> GoalHandle:
        """Publish ``goal`` (the action's Goal message); HardwareError('connection_lost') when disconnected."""
        goal_id = f"{self._prefix}-{next(self._counter)}"
        stamp = ros_duration(time.time())
        handle = GoalHandle(goal_id)
        with self._lock:
            self._goals = {k: g for k, g in self._goals.items() if not g.done}  # keep the table small
            self._goals[goal_id] = handle
        message = {"header": {"stamp": stamp, "frame_id": ""}, "goal_id": {"stamp": stamp, "id": goal_id}, "goal": goal}
        try:
            self.bridge.publish(f"{self.namespace}/goal", f"{self.action_type}Goal", message)
        except Exception:
            with self._lock:
                self._goals.pop(goal_id, None)
            raise
        return handle

    def cancel(self, handle: GoalHandle) -> None:
        """Ask the server to cancel ``handle`` (HardwareError('connection_lost') when disconnected)."""
        self.bridge.publish(f"{self.namespace}/cancel", "actionlib_msgs/GoalID",
                            {"stamp": {"secs": 0, "nsecs": 0}, "id": handle.goal_id})

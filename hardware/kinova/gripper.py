"""The Jaco2's two-finger gripper through the kinova-ros finger action, in metres at the adapter boundary.

Openings go to ``/<prefix>_driver/fingers_action/finger_positions`` as finger
units (``hardware.kinova.units``: units -> angle -> the jaco2.toml opening
table); measured positions come from ``out/finger_position``. The driver ends
a finger goal as *succeeded* when the fingers reach it (within 64 units) and,
when they stall for half a second (what a grasped object does), as *aborted*
(current kinova-ros, ``kinova_fingers_action.cpp``) or *preempted* (older
releases): a close that stalled after the fingers moved is a finished close,
not a driver error. "Holds an object" is read from the positions: a close
finished with both fingers short of the commanded position by more than
HOLD_MARGIN_UNITS.

The kinova-ros finger action has no force input (the fingers close under the
arm's own current limit), so ``close(force)`` cannot honour a grip force; it
only closes.
"""
from __future__ import annotations

import threading
import time

import numpy as np

from hardware.errors import HardwareError, HardwareReason
from hardware.kinova.actionlib import ABORTED, PREEMPTED, REJECTED, SUCCEEDED, ActionClient, GoalHandle
from hardware.kinova.bridge import Bridge
from hardware.kinova.driver import DriverNode
from hardware.kinova.units import closed_finger_units, finger_units_from_opening, opening_from_finger_units
from hardware.robot_description import load_description
from hardware.types import GripperStatus

HOLD_MARGIN_UNITS = 250.0  # ~0.05 rad of finger angle; the driver's own arrival tolerance is 64 units
GOAL_TIMEOUT_S = 6.0  # a full close takes ~2 s on the Jaco2; the driver's stall check ends a blocked one in 0.5 s
ACCEPT_TIMEOUT_S = 3.0
STATE_MAX_AGE_S = 1.0


class KinovaGripper:
    """Implements hardware.interfaces.Gripper over rosbridge."""

    def __init__(self, bridge: Bridge, driver: DriverNode):
        self.max_opening = float(load_description().config["gripper"]["max_opening"])
        self._bridge = bridge
        self._driver = driver
        self._fingers_topic = driver.topic("out/finger_position")
        self._lock = threading.RLock()
        self._measured: np.ndarray | None = None  # finger1, finger2 in driver units
        self._measured_at = 0.0
        self._target: float | None = None
        self._closing = False
        self._pending_goal: dict | None = None  # waiting for in/start
        self._goal: GoalHandle | None = None
        self._commanded_at = 0.0
        self._units_at_command: float | None = None
        self._finished = True
        self._problem: HardwareError | None = None  # why the last command ended short
        self._action = ActionClient(bridge, driver.topic("fingers_action/finger_positions"), "kinova_msgs/SetFingersPositionAction")
        bridge.subscribe(self._fingers_topic, "kinova_msgs/FingerPosition", self._finger_position)
        bridge.on_lost(self._connection_lost)

    def _finger_position(self, msg: dict) -> None:
        try:
            units = np.array([float(msg["finger1"]), float(msg["finger2"])])
        except (KeyError, TypeError, ValueError):
            return
        with self._lock:
            self._measured, self._measured_at = units, time.monotonic()

    @property
    def has_measurement(self) -> bool:
        return self._measured is not None

    @property
    def action_server_seen(self) -> bool:
        return self._action.last_status is not None

    def finger_units(self) -> np.ndarray:
        """The latest measured finger positions (driver units, fingers 1 and 2)."""
        with self._lock:
            if self._measured is None:
                raise HardwareError(HardwareReason.TIMEOUT, f"no finger positions received on {self._fingers_topic}: is the kinova driver running?")
            return self._measured.copy()

    # -- commands -----------------------------------------------------------------------------------
    def open(self, width: float | None = None) -> None:
        width = self.max_opening if width is None else float(np.clip(width, 0.0, self.max_opening))
        self._command(float(finger_units_from_opening(width)), closing=False)

    def close(self, force: float | None = None) -> None:
        """Close until the fingers meet or stall on an object (``force`` is not available on the Jaco2's finger action)."""
        self._command(closed_finger_units(), closing=True)

    def _command(self, units: float, closing: bool) -> None:
        if not self._bridge.connected:
            raise HardwareError(HardwareReason.CONNECTION_LOST, f"gripper command refused: rosbridge at {self._bridge.url} is not connected")
        with self._lock:
            self._target, self._closing = units, closing
            self._pending_goal = {"fingers": {"finger1": units, "finger2": units, "finger3": 0.0}}
            self._goal, self._finished, self._problem = None, False, None
            self._commanded_at = time.monotonic()
            self._units_at_command = float(np.mean(self._measured)) if self._measured is not None else None
            self._advance()

    def _finish(self, problem: HardwareError | None = None) -> None:
        self._finished, self._problem, self._pending_goal = True, problem, None

    def _advance(self) -> None:
        """Send after in/start, then follow the goal; caller holds the lock."""
        if self._finished:
            return
        now = time.monotonic()
        if self._pending_goal is not None:
            goal, problem = self._driver.send_when_ready(self._action, self._pending_goal)
            if problem is not None:
                self._finish(problem)
                return
            if goal is None:
                return
            self._goal, self._pending_goal = goal, None
            self._commanded_at = now  # the goal's own time starts now (in/start may have waited for a halted trajectory)
        goal = self._goal
        if goal.state in (SUCCEEDED, PREEMPTED) or (goal.state == ABORTED and self._stalled_closing()):
            if self._measured_at > goal.ended_at:  # the positions read now are those the goal ended at
                self._finish()
                return
        elif goal.state == REJECTED:
            self._finish(HardwareError(HardwareReason.GOAL_REJECTED,
                                       f"the driver rejected the finger goal ({goal.text or 'no reason given'})"))
            return
        elif goal.state == ABORTED:
            self._finish(HardwareError(HardwareReason.DRIVER_ERROR,
                                       f"the driver aborted the finger goal ({goal.text or 'no reason given'})"))
            return
        elif goal.done:
            self._finish(HardwareError(HardwareReason.DRIVER_ERROR, f"the finger goal ended as {goal.state_name}"))
            return
        elif goal.state is None and now - goal.sent_at > ACCEPT_TIMEOUT_S:
            self._cancel_quietly(goal)
            self._finish(HardwareError(HardwareReason.TIMEOUT,
                                       f"the driver did not accept the finger goal within {ACCEPT_TIMEOUT_S:g} s"))
            return
        if now - self._commanded_at > GOAL_TIMEOUT_S:
            self._cancel_quietly(goal)
            self._finish(HardwareError(HardwareReason.TIMEOUT, f"the fingers did not finish within {GOAL_TIMEOUT_S:g} s"))

    def _stalled_closing(self) -> bool:
        """A close the driver aborted after the fingers had moved: they stalled (on an object), as kinova-ros
        reports it. An abort before they moved (the arm stopped, a driver fault) stays a driver error."""
        if not self._closing or self._measured is None or self._units_at_command is None:
            return False
        return float(np.mean(self._measured)) - self._units_at_command > HOLD_MARGIN_UNITS

    def _cancel_quietly(self, goal: GoalHandle) -> None:
        try:
            self._action.cancel(goal)
        except HardwareError:
            pass

    def status(self) -> GripperStatus:
        with self._lock:
            self._advance()
            units = self._measured
            stale = units is None or time.monotonic() - self._measured_at > STATE_MAX_AGE_S
            opening = float(opening_from_finger_units(float(np.mean(units)))) if units is not None else 0.0
            if not self._bridge.connected:
                return GripperStatus(opening, moving=False, holds_object=False, reason=HardwareReason.CONNECTION_LOST,
                                     detail=f"rosbridge at {self._bridge.url} is not connected")
            if stale:
                return GripperStatus(opening, moving=False, holds_object=False, reason=HardwareReason.TIMEOUT,
                                     detail=f"no finger positions on {self._fingers_topic} for over {STATE_MAX_AGE_S:g} s")
            if not self._finished:
                return GripperStatus(opening, moving=True, holds_object=False)
            if self._problem is not None:
                return GripperStatus(opening, moving=False, holds_object=False, reason=self._problem.reason,
                                     detail=str(self._problem))
            if not self._closing:
                return GripperStatus(opening, moving=False, holds_object=False)
            holds = bool(np.all(units < self._target - HOLD_MARGIN_UNITS))
            return GripperStatus(opening, moving=False, holds_object=holds,
                                 reason=None if holds else HardwareReason.CLOSED_EMPTY)

    def _connection_lost(self) -> None:
        with self._lock:
            if not self._finished:
                self._finish(HardwareError(HardwareReason.CONNECTION_LOST,
                                           f"rosbridge at {self._bridge.url} dropped during the finger motion"))

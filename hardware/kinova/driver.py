"""The kinova-ros driver node's run state, shared by the arm and the gripper: ``in/stop`` and ``in/start``.

``in/stop`` halts the arm at once and makes the driver ignore every motion
command (joint velocities, trajectories, finger goals) until ``in/start``.
The adapter therefore remembers that it stopped the driver and calls
``in/start`` before the next command; the command waits for that answer
(polled, never blocking) so it cannot reach the driver first.

``in/start`` itself waits while a trajectory halted by ``in/stop`` may still
run on the trajectory server: its controller keeps streaming the rest of the
trajectory's velocities, which a started driver would obey again.
"""
from __future__ import annotations

import threading
import time

from hardware.errors import HardwareError, HardwareReason
from hardware.kinova.bridge import Bridge, PendingCall

SERVICE_TIMEOUT_S = 2.0  # the driver answers stop/start within milliseconds; seconds mean it is gone


class DriverNode:
    """``/<prefix>_driver``: its topic names and its stop / start services."""

    def __init__(self, bridge: Bridge, prefix: str):
        self.bridge = bridge
        self.prefix = prefix
        self.node = f"/{prefix}_driver"
        self._lock = threading.Lock()
        # Unknown at connection: an earlier session's shutdown (or a person) may have left the driver stopped,
        # and a stopped driver ignores goals (a trajectory then "succeeds" by the clock without moving). So the
        # first command calls in/start, which a running driver takes as a no-op.
        self._stopped = True
        self._start: PendingCall | None = None
        self._start_sent = 0.0
        self._stop_call = None  # the last in/stop call (a PendingCall)
        self._halted: tuple | None = None  # (goal handle, latest end) of a trajectory halted by in/stop

    @property
    def stopped(self) -> bool:
        """This adapter stopped the driver and has not started it again."""
        return self._stopped

    def topic(self, name: str) -> str:
        return f"{self.node}/{name}"

    def stop(self, halted: tuple | None = None) -> None:
        """Call ``in/stop`` (best effort: when disconnected nothing can be sent, and nothing raises).

        ``halted``: (goal handle, latest end) of a trajectory goal the server may go on running; ``in/start``
        waits until it is done or past that end.
        """
        with self._lock:
            self._stopped = True
            self._start = None
            self._halted = halted or self._halted
        try:
            self._stop_call = self.bridge.call_service(self.topic("in/stop"))
        except HardwareError:
            pass  # the connection is down: the arm sends in/stop again when it is back

    def wait_for_stop(self, timeout: float) -> bool:
        """Before the connection closes: let the last ``in/stop`` call be answered (at most ``timeout`` s), so it is
        not lost in the socket when the executive exits right after a stop."""
        deadline = time.monotonic() + timeout
        while self._stop_call is not None and not self._stop_call.done and time.monotonic() < deadline:
            time.sleep(0.01)
        return self._stop_call is None or self._stop_call.done

    def send_when_ready(self, action, message: dict) -> tuple[object | None, HardwareError | None]:
        """(goal handle, None) once ``message`` is sent on ``action``; (None, None) while ``in/start`` is in flight;
        (None, the HardwareError) when the driver or the connection fails."""
        try:
            ready, problem = self.ready()
            if ready:
                return action.send_goal(message), None
        except HardwareError as exc:
            return None, exc
        return None, problem

    def ready(self) -> tuple[bool, HardwareError | None]:
        """(True, None) when commands may be sent now; (False, None) while ``in/start`` is in flight; (False, the
        HardwareError) on failure.

        Starts the ``in/start`` call when the driver was stopped by this adapter.
        """
        with self._lock:
            if not self._stopped:
                return True, None
            if self._halted is not None:
                goal, latest_end = self._halted
                if not goal.done and time.monotonic() < latest_end:
                    return False, None
                self._halted = None
            if self._start is None:
                self._start = self.bridge.call_service(self.topic("in/start"))  # HardwareError when disconnected
                self._start_sent = time.monotonic()
                return False, None
            if self._start.done:
                if self._start.error is not None:
                    error, self._start = self._start.error, None
                    return False, HardwareError(HardwareReason.DRIVER_ERROR, f"{self.topic('in/start')} failed ({error})")
                self._stopped, self._start = False, None
                return True, None
            if time.monotonic() - self._start_sent > SERVICE_TIMEOUT_S:
                self._start = None
                return False, HardwareError(HardwareReason.TIMEOUT,
                                            f"{self.topic('in/start')} did not answer within {SERVICE_TIMEOUT_S:g} s")
            return False, None

    def connection_lost(self) -> None:
        """A start call in flight on the old connection will never be answered."""
        with self._lock:
            self._start = None

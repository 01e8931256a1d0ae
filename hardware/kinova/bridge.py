"""One rosbridge (v2 JSON protocol) connection over roslibpy, made safe for driving an arm.

roslibpy queues whatever is sent while the connection is down and delivers it
after the next reconnect. For an arm that is the wrong thing: a trajectory
planned before a drop would start moving after it. Every send here therefore
goes to the live connection at once or not at all: sending while disconnected
raises ``HardwareError(HardwareReason.CONNECTION_LOST)``. Subscriptions and advertisements
are renewed at once on every reconnect (roslibpy's own renewal waits a second).

Callbacks (topic messages, service responses, connection events) run on
roslibpy's event-loop thread: they must be short and must not block.
"""
from __future__ import annotations

import logging
import threading
from typing import Callable
from urllib.parse import urlsplit

import roslibpy
from roslibpy.core import RosTimeoutError

from hardware.errors import HardwareError, HardwareReason

TRANSPORT = "asyncio"  # per-process event loop of autobahn's asyncio flavour; no twisted reactor singleton
RECONNECT_MAX_DELAY_S = 5.0  # keep trying to come back every few seconds, never hours (roslibpy's default)
PING_INTERVAL_S = 1.0  # websocket pings reveal a dead link (cable, Wi-Fi) without waiting for TCP's timeout
PING_TIMEOUT_S = 3.0

# roslibpy warns on stderr about its reconnect attempts; this adapter reports the same events as HardwareError
# reasons and MotionStatus, so a command line stays one line. An application that sets a level keeps its own.
if logging.getLogger("roslibpy").level == logging.NOTSET:
    logging.getLogger("roslibpy").setLevel(logging.ERROR)


def parse_url(url: str) -> tuple[str, int]:
    """(host, port) of a ``ws://HOST:PORT`` rosbridge address; HardwareError('bad_url') otherwise."""
    parts = urlsplit(url)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme not in ("ws", "wss") or not parts.hostname or port is None:
        raise HardwareError(HardwareReason.BAD_URL, f"rosbridge address {url!r} is not ws://HOST:PORT (e.g. ws://192.168.1.10:9090)")
    return parts.hostname, port


class PendingCall:
    """A service call in flight: ``done`` once answered; ``error`` is None or why it failed."""

    def __init__(self, service: str):
        self.service = service
        self.result: dict | None = None
        self.error: str | None = None
        self._event = threading.Event()

    @property
    def done(self) -> bool:
        return self._event.is_set()

    def finish(self, result: dict | None, error: str | None) -> None:
        if not self._event.is_set():
            self.result, self.error = result, error
            self._event.set()

    def wait(self, timeout: float) -> bool:
        return self._event.wait(timeout)


class Bridge:
    """A rosbridge connection with live-only sends, renewed subscriptions and loss / return listeners."""

    def __init__(self, url: str, timeout: float):
        self.url = url
        parse_url(url)
        self._lock = threading.RLock()
        self._losses = 0
        self._connected = False
        self._closed = False
        self._subscriptions: dict[str, dict] = {}  # topic -> subscribe op
        self._advertised: dict[str, dict] = {}  # topic -> advertise op
        self._on_lost: list[Callable[[], None]] = []
        self._on_back: list[Callable[[], None]] = []
        self._ids = 0
        self._proto = None  # the connection the subscriptions were last renewed on
        self._ros = roslibpy.Ros(url, transport=TRANSPORT)
        factory = self._ros.factory
        factory.maxDelay = RECONNECT_MAX_DELAY_S
        factory.setProtocolOptions(autoPingInterval=PING_INTERVAL_S, autoPingTimeout=PING_TIMEOUT_S)
        self._ros.on("ready", self._ready)
        self._ros.on("close", self._lost)
        try:
            self._ros.run(timeout=timeout)
            # A connection that became ready before the listener above was attached: take it up now.
            self._ros.factory.on_ready(self._ready)
        except RosTimeoutError:
            self._abandon()
            raise HardwareError(
                HardwareReason.BRIDGE_UNREACHABLE,
                f"no rosbridge answered at {url} within {timeout:g} s: start `roslaunch rosbridge_server "
                f"rosbridge_websocket.launch` on the robot's ROS machine and check the address") from None

    # -- connection state ---------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        with self._lock:
            return self._connected and not self._closed

    def on_lost(self, callback: Callable[[], None]) -> None:
        self._on_lost.append(callback)

    def on_back(self, callback: Callable[[], None]) -> None:
        self._on_back.append(callback)

    def _ready(self, proto) -> None:
        with self._lock:
            if self._closed or proto is self._proto:
                return proto
            self._proto = proto
            # Renew this client's topics on the new connection before anyone may send on it.
            for op in list(self._advertised.values()) + list(self._subscriptions.values()):
                proto.send_ros_message(roslibpy.Message(op))
            reconnect = self._losses > 0
            self._connected = True
        if reconnect:
            for callback in self._on_back:
                callback()
        return proto

    def _lost(self, _proto) -> None:
        with self._lock:
            was_connected = self._connected
            self._connected = False
            self._proto = None
            self._losses += 1
        if was_connected and not self._closed:
            for callback in self._on_lost:
                callback()

    # -- sending --------------------------------------------------------------------------------
    def next_id(self, prefix: str) -> str:
        with self._lock:
            self._ids += 1
            return f"{prefix}:{self._ids}"

    def _send(self, op: dict, deliver: Callable | None = None) -> None:
        """Send ``op`` on the current connection, or raise connection_lost; never later, never on another one.

        The message goes straight to the live protocol object: roslibpy's ``on_ready`` would queue it for the
        next connection, and takes the event emitter's lock, which its own thread holds while it runs our
        callbacks (a lock-order deadlock with the adapters' locks).
        """
        with self._lock:
            if self._closed:
                raise HardwareError(HardwareReason.CONNECTION_LOST, f"the rosbridge connection to {self.url} was shut down")
            proto = self._proto if self._connected else None
            if proto is None:
                raise HardwareError(HardwareReason.CONNECTION_LOST, f"rosbridge at {self.url} is not connected (reconnecting)")
            if deliver is None:
                proto.send_ros_message(roslibpy.Message(op))  # schedules the write on roslibpy's loop; never blocks
            else:
                deliver(proto)

    def advertise(self, topic: str, message_type: str) -> None:
        op = {"op": "advertise", "id": self.next_id(f"advertise:{topic}"), "topic": topic, "type": message_type}
        with self._lock:
            if topic in self._advertised:
                return
            self._advertised[topic] = op
        self._send(op)

    def publish(self, topic: str, message_type: str, msg: dict) -> None:
        """Publish once on this connection (HardwareError('connection_lost') when down)."""
        self.advertise(topic, message_type)
        self._send({"op": "publish", "id": self.next_id(f"publish:{topic}"), "topic": topic, "msg": msg})

    def subscribe(self, topic: str, message_type: str, callback: Callable[[dict], None],
                  throttle_ms: int = 0, queue_length: int = 1) -> None:
        op = {"op": "subscribe", "id": self.next_id(f"subscribe:{topic}"), "topic": topic, "type": message_type,
              "throttle_rate": int(throttle_ms), "queue_length": int(queue_length), "compression": "none"}
        with self._lock:
            if topic in self._subscriptions:
                raise ValueError(f"{topic} is already subscribed")
            self._subscriptions[topic] = op
        self._ros.on(topic, callback)
        self._send(op)

    def unsubscribe(self, topic: str, callback: Callable[[dict], None]) -> None:
        """End a subscription (no-op when there is none; when disconnected, it is simply not renewed)."""
        with self._lock:
            op = self._subscriptions.pop(topic, None)
        if op is None:
            return
        self._ros.off(topic, callback)
        try:
            self._send({"op": "unsubscribe", "id": op["id"], "topic": topic})
        except HardwareError:
            pass

    def call_service(self, service: str, args: dict | None = None) -> PendingCall:
        """Start a service call; the returned PendingCall is finished by the response (the caller owns the timeout)."""
        pending = PendingCall(service)
        op = {"op": "call_service", "id": self.next_id(f"call_service:{service}"), "service": service, "args": args or {}}

        def deliver(proto):
            proto.send_ros_service_request(
                roslibpy.Message(op),
                lambda response: pending.finish(dict(response), None),
                lambda error: pending.finish(None, str(error) or "the service reported failure"))

        self._send(op, deliver)
        return pending

    # -- shutdown -------------------------------------------------------------------------------
    def _abandon(self) -> None:
        """Stop roslibpy's background reconnect attempts for good."""
        self._ros.factory.maxRetries = 0
        if self._ros.is_connected:
            self._ros.close()

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
        try:
            self._abandon()
        except RosTimeoutError:
            pass  # the link is already gone: nothing left to close

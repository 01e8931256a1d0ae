"""A rosbridge-protocol websocket server backed by the pybullet workcell: the kinova-ros driver, for tests.

It speaks the rosbridge v2 JSON protocol (subscribe / unsubscribe / advertise /
publish / call_service -> publish / service_response; never the ``status`` op,
which roslibpy cannot parse) over a minimal RFC 6455 server on the standard
library, bound to 127.0.0.1. Behind it, the subset of kinova-ros (noetic-devel)
the adapter uses, in the driver's real units, behaving as its sources do (each
behaviour's comment names the file it mirrors; rosbridge_suite ros1 for the
bridge). What only a real arm can confirm is in docs/kinova.md.

- ``/j2s6s200_driver/out/joint_angles`` (degrees) and ``out/finger_position``
  (finger units, angle = units * 80 / 6800 deg), at ``state_hz``
- ``/j2s6s200/follow_joint_trajectory`` and
  ``/j2s6s200_driver/fingers_action/finger_positions`` as ROS 1 actionlib
  servers over topics (status list at 5 Hz, result on the result topic)
- ``/j2s6s200_driver/in/stop`` / ``in/start``
- a RealSense-style camera: colour rgb8, aligned depth 16UC1 (mm) with its own
  stamp, camera info

The simulation steps in the server's own thread at ``speed`` simulated seconds
per wall second (1 = real time); every pybullet call happens on that thread
(``on_sim(fn)`` runs test code there). Fault knobs for tests:
``reject_trajectories`` (text: the next trajectory goals are rejected),
``ignore_trajectories`` (goals get no status at all), ``arm_ignores_velocities``
(the streamed velocities never move the arm), ``abort_at_end`` (older
releases' end-of-trajectory velocity check), ``controller_silent`` (the
trajectory controller stops reporting: the action server's watchdog),
``drop_connections()`` (close every client socket without a close frame).
What the adapter must never cause is recorded: ``driver_crashed`` (why the
driver process died), ``resumed_streams`` (in/start while a halted
trajectory's velocities were still being streamed).
"""
from __future__ import annotations

import base64
import hashlib
import json
import queue
import socket
import struct
import threading
import time
from concurrent.futures import Future

import numpy as np

from hardware.errors import HardwareError
from hardware.kinova.units import (
    closed_finger_units,
    finger_angle_from_units,
    finger_units_from_angle,
    ros_duration,
    seconds_from_ros,
)
from hardware.robot_description import opening_from_finger_angle
from hardware.sim import SimWorkcell
from hardware.types import JointTrajectory, MotionState

WS_GUID = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11"
PENDING, ACTIVE, PREEMPTED, SUCCEEDED, ABORTED, REJECTED = 0, 1, 2, 3, 4, 5
TERMINAL = {PREEMPTED, SUCCEEDED, ABORTED, REJECTED}
FINGER_TOLERANCE = 64.0  # units; the driver's default arrival tolerance (6400 * 0.01)
STATUS_HZ = 5.0
STATUS_KEEP_S = 5.0  # actionlib keeps finished goals in the status list this long
MAX_STEPS_PER_LOOP = 48
WATCHDOG_S = 5.0  # joint_trajectory_action_server.cpp watchdog(): no controller state for 5 s aborts the goal
FINGER_LOOP_S = 0.1  # kinova_fingers_action.cpp: the goal's loop polls stop / pre-emption at its rate_hz_
DEPTH_LAG_S = 0.012  # realsense2_camera: the aligned depth carries the depth sensor's stamp, not the colour's


def _stamp() -> dict:
    return ros_duration(time.time())


class _Client:
    """One websocket connection: handshake, frame reading on its own thread, locked frame writing."""

    def __init__(self, sock: socket.socket, server: "RosbridgeSimServer"):
        self.sock = sock
        self.server = server
        self.send_lock = threading.Lock()
        self.alive = True
        self.thread = threading.Thread(target=self._run, daemon=True, name="rosbridge-sim-client")

    def _read_exact(self, n: int) -> bytes:
        data = b""
        while len(data) < n:
            chunk = self.sock.recv(n - len(data))
            if not chunk:
                raise ConnectionError("peer closed")
            data += chunk
        return data

    def _handshake(self) -> None:
        request = b""
        while b"\r\n\r\n" not in request:
            chunk = self.sock.recv(4096)
            if not chunk or len(request) > 65536:
                raise ConnectionError("bad handshake")
            request += chunk
        headers = {}
        for line in request.decode("latin-1").split("\r\n")[1:]:
            if ":" in line:
                key, value = line.split(":", 1)
                headers[key.strip().lower()] = value.strip()
        accept = base64.b64encode(hashlib.sha1((headers["sec-websocket-key"] + WS_GUID).encode()).digest()).decode()
        self.sock.sendall(("HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                           f"Sec-WebSocket-Accept: {accept}\r\n\r\n").encode())

    def _frame(self) -> tuple[int, bytes]:
        b0, b1 = self._read_exact(2)
        opcode, length = b0 & 0x0F, b1 & 0x7F
        if length == 126:
            length = struct.unpack(">H", self._read_exact(2))[0]
        elif length == 127:
            length = struct.unpack(">Q", self._read_exact(8))[0]
        mask = self._read_exact(4) if b1 & 0x80 else b"\0\0\0\0"
        payload = np.frombuffer(self._read_exact(length), dtype=np.uint8)
        key = np.frombuffer((mask * (length // 4 + 1))[:length], dtype=np.uint8)
        return opcode | (b0 & 0x80), (payload ^ key).tobytes()

    def _run(self) -> None:
        try:
            self._handshake()
            self.server._opened(self)
            message = b""
            while self.alive:
                header, payload = self._frame()
                fin, opcode = header & 0x80, header & 0x0F
                if opcode == 0x8:
                    self.send(payload[:2], opcode=0x8)
                    break
                if opcode == 0x9:
                    self.send(payload, opcode=0xA)
                    continue
                if opcode in (0x0, 0x1, 0x2):
                    message += payload
                    if fin:
                        self.server._handle(self, json.loads(message.decode("utf-8")))
                        message = b""
        except (OSError, ConnectionError, ValueError, KeyError):
            pass
        finally:
            self.drop()

    def send(self, payload: bytes, opcode: int = 0x1) -> None:
        n = len(payload)
        if n < 126:
            header = struct.pack(">BB", 0x80 | opcode, n)
        elif n < 65536:
            header = struct.pack(">BBH", 0x80 | opcode, 126, n)
        else:
            header = struct.pack(">BBQ", 0x80 | opcode, 127, n)
        with self.send_lock:
            if not self.alive:
                return
            self.server.bytes_sent += len(header) + n
            try:
                self.sock.sendall(header + payload)
            except OSError:
                self.alive = False

    def send_json(self, message: dict) -> None:
        self.send(json.dumps(message).encode("utf-8"))

    def drop(self) -> None:
        """Close the socket without a close frame (a network loss, as the client sees it)."""
        self.alive = False
        try:
            self.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        self.sock.close()
        self.server._closed(self)


class _ActionServer:
    """The goal table of one ROS 1 actionlib server; publishes its status list and results."""

    def __init__(self, server: "RosbridgeSimServer", namespace: str, result_type: str):
        self.server = server
        self.namespace = namespace
        self.result_type = result_type
        self.goals: dict[str, dict] = {}  # id -> {"stamp", "state", "text", "ended"}

    def add(self, goal_id: dict, state: int, text: str = "") -> dict:
        entry = {"goal_id": goal_id, "state": state, "text": text, "ended": None}
        self.goals[goal_id["id"]] = entry
        if state in TERMINAL:
            self.finish(entry, state, text)
        return entry

    def finish(self, entry: dict, state: int, text: str = "", result: dict | None = None) -> None:
        entry["state"], entry["text"], entry["ended"] = state, text, time.monotonic()
        self.server.publish(f"{self.namespace}/result", {
            "header": {"stamp": _stamp(), "frame_id": ""},
            "status": {"goal_id": entry["goal_id"], "status": state, "text": text},
            "result": result or {},
        })

    def publish_status(self) -> None:
        now = time.monotonic()
        self.goals = {k: g for k, g in self.goals.items() if g["ended"] is None or now - g["ended"] < STATUS_KEEP_S}
        self.server.publish(f"{self.namespace}/status", {
            "header": {"stamp": _stamp(), "frame_id": ""},
            "status_list": [{"goal_id": g["goal_id"], "status": g["state"], "text": g["text"]} for g in self.goals.values()],
        })


class RosbridgeSimServer:
    """``with RosbridgeSimServer(scene, seed, speed=2.0) as server: connect(server.url, ...)``."""

    def __init__(self, scene="single", seed: int = 0, speed: float = 1.0, prefix: str = "j2s6s200",
                 camera_size: tuple[int, int] = (320, 240), depth_noise: bool = False, state_hz: float = 20.0,
                 camera_hz: float = 3.0, cell: SimWorkcell | None = None, finger_stall_state: int = ABORTED):
        self.cell = cell or SimWorkcell(scene, seed=seed, depth_noise=depth_noise, camera_size=camera_size)
        self.speed = float(speed)
        self.prefix = prefix
        self.driver = f"/{prefix}_driver"
        self.state_hz, self.camera_hz = state_hz, camera_hz
        self.reject_trajectories: str | None = None
        self.ignore_trajectories = False
        self.arm_ignores_velocities = False  # velocity streaming without effect (kinova-ros #115, #384, #398)
        self.abort_at_end = False
        self.controller_silent = False
        self.trajectory_goals: list[str] = []  # goal ids received, in order
        self.cancels: list[str] = []
        self.service_calls: list[str] = []
        self.api_stopped = False
        self.driver_crashed: str | None = None
        self.resumed_streams: list[str] = []
        self.bytes_sent = 0  # every websocket frame to every client
        self.topic_bytes: dict[str, int] = {}  # published messages, per topic
        # How the finger action ends a goal whose fingers stall short of it: kinova-ros noetic-devel's
        # kinova_fingers_action.cpp aborts it; older releases pre-empted it.
        self.finger_stall_state = finger_stall_state
        self._lock = threading.RLock()
        self._clients: list[_Client] = []
        self._subscriptions: dict[str, dict[_Client, dict]] = {}  # topic -> client -> its handler state
        self._inbox: queue.Queue = queue.Queue()
        self._running = True
        self._trajectory = _ActionServer(self, f"/{prefix}/follow_joint_trajectory",
                                         "control_msgs/FollowJointTrajectoryActionResult")
        self._fingers = _ActionServer(self, f"{self.driver}/fingers_action/finger_positions",
                                      "kinova_msgs/SetFingersPositionActionResult")
        self._active_trajectory: dict | None = None  # the action server's active goal, with "end" (sim time)
        self._active_fingers: dict | None = None
        self._finger_target = 0.0
        self._finger_commanded_at = 0.0
        self._finger_cancel_at: float | None = None
        self._listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._listener.bind(("127.0.0.1", 0))
        self._listener.listen(8)
        self._listener.settimeout(0.2)
        self.port = self._listener.getsockname()[1]
        self.url = f"ws://127.0.0.1:{self.port}"
        self._accept_thread = threading.Thread(target=self._accept_loop, daemon=True, name="rosbridge-sim-accept")
        self._sim_thread = threading.Thread(target=self._sim_loop, daemon=True, name="rosbridge-sim-physics")
        self._accept_thread.start()
        self._sim_thread.start()

    # -- websocket side -------------------------------------------------------------------------
    def _accept_loop(self) -> None:
        while self._running:
            try:
                sock, _ = self._listener.accept()
            except socket.timeout:
                continue
            except OSError:
                return
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            _Client(sock, self).thread.start()

    def _opened(self, client: _Client) -> None:
        with self._lock:
            self._clients.append(client)

    def _closed(self, client: _Client) -> None:
        with self._lock:
            if client in self._clients:
                self._clients.remove(client)
            for subscribers in self._subscriptions.values():
                subscribers.pop(client, None)

    @property
    def client_count(self) -> int:
        with self._lock:
            return len(self._clients)

    def drop_connections(self) -> None:
        with self._lock:
            clients = list(self._clients)
        for client in clients:
            client.drop()

    def _handle(self, client: _Client, message: dict) -> None:
        op = message.get("op")
        if op == "subscribe":
            with self._lock:
                self._subscriptions.setdefault(message["topic"], {})[client] = {
                    "throttle": float(message.get("throttle_rate", 0)) / 1000.0,
                    "queue_length": int(message.get("queue_length", 0)), "last": 0.0, "pending": None}
        elif op == "unsubscribe":
            with self._lock:
                self._subscriptions.get(message["topic"], {}).pop(client, None)
        elif op in ("publish", "call_service"):
            self._inbox.put((client, message))
        # advertise / unadvertise need no bookkeeping: any client may publish to the driver's input topics

    def publish(self, topic: str, msg: dict) -> None:
        """Hand ``msg`` to each subscriber's handler, as rosbridge_library's subscription_modifiers.py does.

        No throttle: sent now. A throttle with queue_length 0 (ThrottleMessageHandler): the first message of
        each window is sent, the others dropped. A throttle with a queue (QueueMessageHandler, roslibpy's
        default queue_length 1 included): sent now if the window has passed, otherwise it waits in the queue,
        a newer message replacing it, and goes out when the window ends (``_flush_queues``).
        """
        now = time.monotonic()
        text = json.dumps({"op": "publish", "topic": topic, "msg": msg}).encode("utf-8")
        with self._lock:
            send = []
            for client, sub in self._subscriptions.get(topic, {}).items():
                if sub["throttle"] == 0 or (now - sub["last"] >= sub["throttle"] and sub["pending"] is None):
                    sub["last"] = now
                    send.append(client)
                elif sub["queue_length"] > 0:
                    sub["pending"] = text
        for client in send:
            self._send_message(client, topic, text)

    def _flush_queues(self) -> None:
        now = time.monotonic()
        with self._lock:
            due = []
            for topic, subscribers in self._subscriptions.items():
                for client, sub in subscribers.items():
                    if sub["pending"] is not None and now - sub["last"] >= sub["throttle"]:
                        due.append((client, topic, sub["pending"]))
                        sub["pending"], sub["last"] = None, now
        for client, topic, text in due:
            self._send_message(client, topic, text)

    def _send_message(self, client: _Client, topic: str, text: bytes) -> None:
        self.topic_bytes[topic] = self.topic_bytes.get(topic, 0) + len(text)
        client.send(text)

    def subscribed(self, topic: str) -> bool:
        with self._lock:
            return bool(self._subscriptions.get(topic))

    # -- the simulated driver (sim thread) ------------------------------------------------------------
    def on_sim(self, fn, timeout: float = 10.0):
        """Run ``fn()`` on the simulation thread (between physics steps) and return its result."""
        future: Future = Future()
        self._inbox.put((None, (fn, future)))
        return future.result(timeout=timeout)

    def _sim_loop(self) -> None:
        world = self.cell.world
        wall0, sim0 = time.monotonic(), world.now()
        next_state = next_status = next_camera = 0.0
        depth_due: tuple[float, dict] | None = None
        while self._running:
            self._drain_inbox()
            now = time.monotonic()
            target = sim0 + self.speed * (now - wall0)
            steps = min(int((target - world.now()) * world.rate_hz), MAX_STEPS_PER_LOOP)
            if steps > 0:
                world.step(steps)
            else:
                time.sleep(0.002)
            if world.now() < target - 0.5:  # fell behind (loaded machine): let simulated time slip, do not race
                wall0, sim0 = time.monotonic(), world.now()
            self._follow_goals()
            self._flush_queues()
            if now >= next_state:
                next_state = now + 1.0 / self.state_hz
                self._publish_state()
            if now >= next_status:
                next_status = now + 1.0 / STATUS_HZ
                self._trajectory.publish_status()
                if self.driver_crashed is None:  # the finger action lives in the driver's process
                    self._fingers.publish_status()
            if depth_due is not None and (now >= depth_due[0] or now >= next_camera):
                self.publish("/camera/aligned_depth_to_color/image_raw", depth_due[1])
                depth_due = None
            if now >= next_camera:
                next_camera = now + 1.0 / self.camera_hz
                depth_due = self._publish_colour()

    def _drain_inbox(self) -> None:
        while True:
            try:
                client, message = self._inbox.get_nowait()
            except queue.Empty:
                return
            if client is None:
                fn, future = message
                try:
                    future.set_result(fn())
                except BaseException as exc:
                    future.set_exception(exc)
            elif message["op"] == "publish":
                self._on_publish(message["topic"], message.get("msg", {}))
            else:
                self._on_service(client, message)

    def _publish_state(self) -> None:
        if self.driver_crashed is not None:
            return
        degrees = np.degrees(self.cell.arm.joint_positions())
        angles = {f"joint{i + 1}": float(d) for i, d in enumerate(degrees)}
        angles["joint7"] = 0.0
        self.publish(f"{self.driver}/out/joint_angles", angles)
        units = finger_units_from_angle(self.cell.gripper.finger_angles())
        self.publish(f"{self.driver}/out/finger_position",
                     {"finger1": float(units[0]), "finger2": float(units[1]), "finger3": 0.0})

    def _publish_colour(self) -> tuple[float, dict] | None:
        """Camera info and colour now; the aligned depth (returned, to publish at its time) a little later with
        its own stamp, as realsense2_camera publishes two sensors' frames."""
        colour, depth, info = "/camera/color/image_raw", "/camera/aligned_depth_to_color/image_raw", "/camera/color/camera_info"
        camera = self.cell.camera
        taken = time.time()
        header = {"stamp": ros_duration(taken), "frame_id": "camera_color_optical_frame"}
        w, h = camera.width, camera.height
        self.publish(info, {"header": header, "width": w, "height": h, "distortion_model": "plumb_bob",
                            "D": [0.0] * 5, "K": camera.K.flatten().tolist(), "R": np.eye(3).flatten().tolist(),
                            "P": np.hstack([camera.K, np.zeros((3, 1))]).flatten().tolist()})
        if not (self.subscribed(colour) or self.subscribed(depth)):
            return None  # rendering is the expensive part: only for an audience
        frame = camera.capture()
        millimetres = np.clip(np.round(np.nan_to_num(frame.depth) * 1000.0), 0, 65535).astype("<u2")
        self.publish(colour, {"header": header, "height": h, "width": w, "encoding": "rgb8", "is_bigendian": 0,
                              "step": w * 3, "data": base64.b64encode(frame.rgb.tobytes()).decode()})
        depth_header = {"stamp": ros_duration(taken + DEPTH_LAG_S), "frame_id": "camera_color_optical_frame"}
        return time.monotonic() + DEPTH_LAG_S, {
            "header": depth_header, "height": h, "width": w, "encoding": "16UC1", "is_bigendian": 0,
            "step": w * 2, "data": base64.b64encode(millimetres.tobytes()).decode()}

    # -- joint_trajectory_action_server.cpp and kinova_joint_trajectory_controller.cpp ------------------
    def _controller_gets_empty_trajectory(self, why: str) -> None:
        """The action server publishes an empty trajectory to stop the controller; the controller's commandCB
        reads points[0] of it (kinova_joint_trajectory_controller.cpp), and the driver process dies
        (kinova-ros #191). Its topics and services go silent; the arm stops for want of velocity commands."""
        if self.driver_crashed is None:
            self.driver_crashed = why
            self.cell.arm.stop()
            self._hold_fingers()

    def _hold_fingers(self) -> None:
        """stopAPI halts the fingers where they are."""
        self.cell.gripper.open(self.cell.gripper.status().opening)

    def _on_publish(self, topic: str, msg: dict) -> None:
        if topic == f"{self._trajectory.namespace}/goal":
            self._trajectory_goal(msg)
        elif topic == f"{self._trajectory.namespace}/cancel":
            # cancelCBFollow: empty trajectory to the controller, then setCanceled (PREEMPTED, no text).
            self.cancels.append(msg.get("id", ""))
            active = self._active_trajectory
            if active is not None and msg.get("id", "") in ("", active["goal_id"]["id"]):
                self._controller_gets_empty_trajectory("a trajectory goal was cancelled")
                self._trajectory.finish(active, PREEMPTED)
                self._active_trajectory = None
        elif topic == f"{self._fingers.namespace}/goal":
            self._finger_goal(msg)
        elif topic == f"{self._fingers.namespace}/cancel":
            # kinova_fingers_action.cpp: the goal's loop sees the pre-emption request at its next pass.
            active = self._active_fingers
            if active is not None and msg.get("id", "") in ("", active["goal_id"]["id"]) and self.driver_crashed is None:
                self._finger_cancel_at = self.cell.world.now() + FINGER_LOOP_S

    def _trajectory_goal(self, msg: dict) -> None:
        """goalCBFollow: reject on joint names; pre-empt an active goal (the empty trajectory); accept, and
        send the trajectory to the controller, which streams its velocities to the driver."""
        goal_id = msg["goal_id"]
        self.trajectory_goals.append(goal_id["id"])
        if self.ignore_trajectories:
            return
        trajectory = msg["goal"]["trajectory"]
        names = tuple(self.cell.arm.joint_names)
        if sorted(trajectory["joint_names"]) != sorted(names):
            self._trajectory.add(goal_id, REJECTED)  # setRejected() without a text
            return
        if self.reject_trajectories is not None:
            self._trajectory.add(goal_id, REJECTED, self.reject_trajectories)
            return
        if self._active_trajectory is not None:
            self._controller_gets_empty_trajectory("a new trajectory goal pre-empted the active one")
            self._trajectory.finish(self._active_trajectory, PREEMPTED)
            self._active_trajectory = None
        order = [trajectory["joint_names"].index(n) for n in names]
        points = trajectory["points"]
        times = np.array([seconds_from_ros(p["time_from_start"]) for p in points])
        positions = np.array([[p["positions"][k] for k in order] for p in points])
        velocities = np.array([[p["velocities"][k] for k in order] for p in points]) if points[0]["velocities"] else None
        active = self._trajectory.add(goal_id, ACTIVE)
        active["end"] = self.cell.world.now() + float(times[-1])  # start + the last time_from_start
        active["last_state"] = self.cell.world.now()
        self._active_trajectory = active
        # kinova_arm.cpp jointVelocityCallback: a stopped driver ignores the streamed velocities.
        if self.driver_crashed is None and not self.api_stopped and not self.arm_ignores_velocities:
            try:
                self.cell.arm.execute(JointTrajectory(names, times, positions, velocities))
            except HardwareError:
                pass  # the real controller streams velocities whatever they are; the arm then does not follow

    def _finger_goal(self, msg: dict) -> None:
        goal_id = msg["goal_id"]
        if self.driver_crashed is not None:
            return  # the action server died with the driver: no status at all
        if self._active_fingers is not None:  # SimpleActionServer: a new goal pre-empts the active one
            self._fingers.finish(self._active_fingers, PREEMPTED)
            self._active_fingers, self._finger_cancel_at = None, None
        if self.api_stopped:  # kinova_fingers_action.cpp: "arm is stopped" is logged, the status has no text
            self._fingers.add(goal_id, ABORTED)
            return
        fingers = msg["goal"]["fingers"]
        target = (float(fingers["finger1"]) + float(fingers["finger2"])) / 2.0
        if target >= closed_finger_units() - FINGER_TOLERANCE:
            self.cell.gripper.close()
        else:
            self.cell.gripper.open(float(opening_from_finger_angle(float(finger_angle_from_units(target)))))
        self._finger_target = target
        self._finger_commanded_at = self.cell.world.now()
        self._active_fingers = self._fingers.add(goal_id, ACTIVE)

    def _follow_goals(self) -> None:
        now = self.cell.world.now()
        active = self._active_trajectory
        if active is not None:
            if self.driver_crashed is None and not self.controller_silent:
                active["last_state"] = now
            if now - active["last_state"] > WATCHDOG_S:  # watchdog(): the controller went silent
                self._trajectory.finish(active, ABORTED)
                self._active_trajectory = None
            elif now >= active["end"] and self.driver_crashed is None and not self.controller_silent:
                # controllerStateCB: at the end time, inside the (default: unchecked) goal constraints, succeeded
                # whatever the joints did; with the end-time velocity check of older releases, aborted.
                self._trajectory.finish(active, ABORTED if self.abort_at_end else SUCCEEDED, "",
                                        {"error_code": 0, "error_string": ""})
                self._active_trajectory = None
        fingers = self._active_fingers
        if fingers is None or now - self._finger_commanded_at <= FINGER_LOOP_S:
            return
        units = finger_units_from_angle(self.cell.gripper.finger_angles())
        result = {"fingers": {"finger1": float(units[0]), "finger2": float(units[1]), "finger3": 0.0}}
        if self.api_stopped:  # the loop's first check: the arm is stopped
            self._fingers.finish(fingers, ABORTED, "", result)
        elif self._finger_cancel_at is not None and now >= self._finger_cancel_at:
            self._hold_fingers()  # stopAPI(); startAPI(); setPreempted()
            self._fingers.finish(fingers, PREEMPTED, "", result)
        elif not self.cell.gripper.status().moving:
            reached = bool(np.all(np.abs(units - self._finger_target) <= FINGER_TOLERANCE))
            self._fingers.finish(fingers, SUCCEEDED if reached else self.finger_stall_state, "", result)
        else:
            return
        self._active_fingers, self._finger_cancel_at = None, None

    def _on_service(self, client: _Client, message: dict) -> None:
        service = message["service"]
        self.service_calls.append(service)
        values, ok = {}, True
        if self.driver_crashed is not None and service.startswith(self.driver):
            values, ok = f"Service {service} does not exist", False  # its node is gone
        elif service == f"{self.driver}/in/stop":
            # kinova_arm.cpp stopServiceCallback -> KinovaComm::stopAPI: halt, erase trajectories, ignore
            # commands until in/start. The trajectory goal is not ended: its server ends it by the clock.
            self.api_stopped = True
            self.cell.arm.stop()
            self._hold_fingers()
            values = {"stop_result": "Arm stopped"}
        elif service == f"{self.driver}/in/start":
            # The trajectory controller streams a halted goal's remaining velocities until its end time; a
            # started driver would obey them again.
            active = self._active_trajectory
            if self.api_stopped and active is not None and self.cell.world.now() < active["end"]:
                self.resumed_streams.append(active["goal_id"]["id"])
            self.api_stopped = False
            values = {"start_result": "Arm started"}
        else:
            values, ok = f"Service {service} does not exist", False
        client.send_json({"op": "service_response", "id": message.get("id"), "service": service, "values": values, "result": ok})

    # -- lifetime -------------------------------------------------------------------------------------
    def close(self) -> None:
        if not self._running:
            return
        self._running = False
        self._sim_thread.join(timeout=10)
        self._accept_thread.join(timeout=5)
        self._listener.close()
        self.drop_connections()
        self.cell.close()

    def __enter__(self) -> "RosbridgeSimServer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

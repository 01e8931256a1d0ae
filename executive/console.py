"""The operator console (``executive run --ui [HOST:]PORT``): a web page that shows the camera, takes a click
or a category, shows the tree as it ticks, and stops the arm.

A page is one more client of the runner, like a TCP connection (executive.channels): each websocket text
message is fed through the same LineReader and handed to ``runner.submit_lines``, and the connection is
registered with ``runner.connect``, so a page's instructions get their acks and results like any other
client's; the page sends ``subscribe`` to see every event. The token rule is the same: with a token (needed
off loopback) a page's first message must be ``auth TOKEN``.

Besides the events, a page gets:

- ``console`` (JSON, once): its client name, the detector's categories, the image size, the tree's nodes
  (pre-order, with depth), whether it must authenticate, the latest state and the recent events;
- ``state`` (JSON): each node's status letter (``R``unning, ``S``uccess, ``F``ailure, ``I``nvalid), the running
  instruction and the queue, whenever one of them changed in a tick;
- frames (binary): a 4-byte big-endian header length, a JSON header (``captured_ms``: wall clock at
  capture, ms since the epoch; ``stamp``: robot clock; ``source``: ``perceive`` or ``idle``), then a JPEG.

The page draws the overlays itself from the events (the target's outline and the detector's box in
SelectTarget's end event, the grasps in CorrectPose's and the result): the JPEG stays the plain camera
image, so one encoding serves every page and the overlay is redrawn on each new frame without re-encoding.

Threads: the runner's thread owns the robot (pybullet's client) and only hands over references: the camera
wrapper passes on each frame the tree captures, a post-tick handler compares the node statuses with the last
tick's, and while no instruction runs or waits an idle hook renders a preview image at most every
IDLE_FRAME_PERIOD_S (in simulation without noise, so the seeded depth noise of the cycle's own frames is
untouched). JPEG encoding, JSON and websocket I/O run on the console's own thread, an asyncio loop serving
aiohttp.
"""
from __future__ import annotations

import asyncio
import collections
import itertools
import json
import socket
import struct
import sys
import threading
import time
from pathlib import Path
from typing import Callable
from urllib.parse import urlsplit

import cv2
import numpy as np
from aiohttp import WSMsgType, web

from executive.behaviours.base import stage_label
from executive.channels import LineReader, auth_ack, guarded_address, is_loopback, listening_socket
from executive.defaults import DEFAULT_MAX_CLIENTS
from executive.events import encode
from executive.instructions import MAX_LINE_LENGTH
from executive.runner import Runner

PAGE_DIR = Path(__file__).with_name("console_page")
PAGE_FILES = {"/": "index.html", "/console.js": "console.js", "/console.css": "console.css"}
IDLE_FRAME_PERIOD_S = 0.25  # with the runner's 0.1 s idle poll: a preview every 0.3 s, above the 2 Hz asked
JPEG_QUALITY = 85
RECENT_EVENTS = 200  # replayed to a page that opens mid-run, so it shows the last cycle's results and overlay
MAX_WAITING_MESSAGES = 5000  # a page that reads nothing while this many events wait for it is dropped
STATUS_LETTERS = {"RUNNING": "R", "SUCCESS": "S", "FAILURE": "F", "INVALID": "I"}


class PublishingCamera:
    """The robot's camera, passing each frame it captures on to the console as well."""

    def __init__(self, camera, publish: Callable[[np.ndarray, float, str], None]):
        self.camera = camera
        self._publish = publish

    def capture(self):
        frame = self.camera.capture()
        if frame is not None:
            self._publish(frame.rgb, frame.stamp, "perceive")
        return frame

    def __getattr__(self, name: str):
        return getattr(self.camera, name)


def idle_image_source(stack) -> Callable[[], np.ndarray | None] | None:
    """What renders a preview while idle: the simulation's noise-free render (its cache makes a still scene
    cost a copy), else the camera's own capture (a real camera only hands over its latest image); None
    without a camera."""
    if stack.sim is not None:
        return lambda: stack.sim.camera.render()[0]
    camera = stack.robot.camera
    if camera is None:
        return None
    return lambda: getattr(camera.capture(), "rgb", None)


def tree_nodes(root) -> list:
    """Every node of the tree, pre-order (a parent before its children, as the page lists them), with depth."""
    nodes, stack = [], [(root, 0)]
    while stack:
        node, depth = stack.pop()
        nodes.append((node, depth))
        stack.extend((child, depth + 1) for child in reversed(node.children))
    return nodes


def frame_message(rgb: np.ndarray, stamp: float, source: str, captured_ms: float) -> bytes:
    """The binary message of one frame: header length, JSON header, JPEG."""
    ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR),
                            [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise ValueError("the camera image could not be encoded as JPEG")
    header = json.dumps({"captured_ms": captured_ms, "stamp": round(stamp, 4), "source": source,
                         "width": int(rgb.shape[1]), "height": int(rgb.shape[0])}).encode("utf-8")
    return struct.pack(">I", len(header)) + header + jpeg.tobytes()


class _Page:
    """One websocket client: the messages waiting for it (events as text, then at most the newest frame)."""

    def __init__(self, name: str, websocket: web.WebSocketResponse, authenticated: bool):
        self.name = name
        self.socket = websocket
        self.authenticated = authenticated
        self.registered = False
        self.reader = LineReader()
        self.texts: collections.deque[str] = collections.deque()
        self.frame: bytes | None = None
        self.wake = asyncio.Event()
        self.closing = False


class Console:
    """Serves the console page and its websocket on (host, port); ``address`` is the bound (host, port).

    ``start()`` attaches it to the runner (camera wrapper, post-tick handler, idle hook) and starts its
    thread; ``close()`` detaches it and closes every page.
    """

    def __init__(self, runner: Runner, sock: socket.socket | None = None, token: bytes | None = None,
                 max_clients: int = DEFAULT_MAX_CLIENTS):
        """``sock``: a listening socket (``listening_socket``, bound before anything is built, so a port in
        use is told at once); None: any free loopback port."""
        self.runner = runner
        self.stack = runner.stack
        self.token = token
        self.max_clients = max_clients
        self.sock = sock if sock is not None else listening_socket("127.0.0.1", 0, "--ui")
        self.address = self.sock.getsockname()[:2]
        self._idle_image = idle_image_source(self.stack)
        walked = tree_nodes(runner.tree.root)
        self._nodes = [node for node, _ in walked]
        self._layout = [{"name": stage_label(node.name), "kind": type(node).__name__, "depth": depth}
                        for node, depth in walked]
        self._ids = itertools.count(1)
        self._pages: dict[str, _Page] = {}
        self.pages = 0  # read by the runner's thread: render previews only while someone watches
        self._recent: collections.deque[str] = collections.deque(maxlen=RECENT_EVENTS)
        self._last_event, self._last_text = None, ""  # the console thread's one-event JSON cache (_text)
        self._state_key = None  # the statuses, running instruction and queue after the last tick
        self._state_posted = False
        self._state_text: str | None = None
        self._captured = None  # (rgb, stamp, source, captured_ms) of the newest frame, set by the runner's thread
        self._last_frame: bytes | None = None
        self._last_preview = -float("inf")
        self._loop = asyncio.new_event_loop()
        self._frame_ready: asyncio.Event | None = None
        self._stopped: asyncio.Event | None = None
        self._thread = threading.Thread(target=self._serve, name="console", daemon=True)
        self._running = threading.Event()
        self._camera = None

    @property
    def url(self) -> str:
        host, port = self.address
        return f"http://{f'[{host}]' if ':' in host else host}:{port}/"

    # -- attaching to the runner (called on the runner's thread, before it runs) ----------------
    def start(self) -> "Console":
        self._thread.start()
        if not self._running.wait(timeout=10):
            raise RuntimeError("the console's server did not start within 10 s")
        robot = self.stack.robot
        self._camera = robot.camera
        robot.camera = PublishingCamera(robot.camera, self._publish_frame)
        self.runner.tree.add_post_tick_handler(self._after_tick)
        self.runner.idle_hooks.append(self._preview)
        self.stack.events.listeners.append(self._remember)
        return self

    def close(self) -> None:
        if self._camera is not None:
            self.stack.robot.camera = self._camera
            self.runner.tree.post_tick_handlers.remove(self._after_tick)
            self.runner.idle_hooks.remove(self._preview)
            self.stack.events.listeners.remove(self._remember)
            self._camera = None
        if self._thread.is_alive():
            self._loop.call_soon_threadsafe(self._stopped.set)
            self._thread.join(timeout=5)

    # -- the runner's thread: hand over references, never wait ---------------------------------
    def _post(self, callback: Callable, *args) -> None:
        try:
            self._loop.call_soon_threadsafe(callback, *args)
        except RuntimeError:
            pass  # the console's loop has closed: the executive is shutting down

    def _publish_frame(self, rgb: np.ndarray, stamp: float, source: str) -> None:
        self._captured = (rgb, stamp, source, time.time() * 1000.0)
        self._post(self._frame_ready.set)

    def _preview(self) -> None:
        now = time.monotonic()
        if self._idle_image is None or not self.pages or now - self._last_preview < IDLE_FRAME_PERIOD_S:
            return
        self._last_preview = now
        rgb = self._idle_image()
        if rgb is not None:
            self._publish_frame(rgb, self.stack.robot.now(), "idle")

    def _after_tick(self, tree) -> None:
        queue_ = self.stack.instructions
        current = queue_.current
        key = (tuple([node.status for node in self._nodes]), current, tuple(queue_.pending))
        if key != self._state_key:
            self._state_key = key
            if not self._state_posted:  # ticks faster than the loop takes them: the pages get the newest state
                self._state_posted = True
                self._post(self._state_changed)

    def _remember(self, event: dict) -> None:
        # An event is never changed once emitted: JSON is made on the console's thread, not in the tick.
        self._post(lambda: self._recent.append(self._text(event)))

    # -- the console's thread -----------------------------------------------------------------
    def _text(self, event: dict) -> str:
        """The event's JSON, made once: one emit's posts (the recent list's, then each page's) run back to back."""
        if self._last_event is not event:
            self._last_event, self._last_text = event, encode(event)
        return self._last_text

    def _serve(self) -> None:
        asyncio.set_event_loop(self._loop)
        try:
            self._loop.run_until_complete(self._main())
        finally:
            self._loop.close()

    async def _main(self) -> None:
        self._frame_ready = asyncio.Event()
        self._stopped = asyncio.Event()
        app = web.Application(middlewares=[self._same_machine_only] if is_loopback(self.address[0]) else [])
        app.router.add_get("/socket", self._socket)
        for path, name in PAGE_FILES.items():
            app.router.add_get(path, self._page_file(name))
        runner = web.AppRunner(app, access_log=None, handle_signals=False, shutdown_timeout=1.0)
        await runner.setup()
        await web.SockSite(runner, self.sock).start()
        frames = asyncio.create_task(self._encode_frames())
        self._running.set()
        await self._stopped.wait()
        frames.cancel()
        for page in list(self._pages.values()):
            await page.socket.close()
        await runner.cleanup()

    @staticmethod
    def _page_file(name: str):
        body = (PAGE_DIR / name).read_bytes()
        content_type = {"html": "text/html", "js": "text/javascript", "css": "text/css"}[name.rsplit(".", 1)[1]]

        async def handler(request: web.Request) -> web.Response:
            return web.Response(body=body, content_type=content_type, charset="utf-8",
                                headers={"Cache-Control": "no-cache"})

        return handler

    async def _encode_frames(self) -> None:
        while True:
            await self._frame_ready.wait()
            self._frame_ready.clear()
            rgb, stamp, source, captured_ms = self._captured
            self._last_frame = await self._loop.run_in_executor(None, frame_message, rgb, stamp, source, captured_ms)
            for page in self._pages.values():
                if page.authenticated:
                    page.frame = self._last_frame  # a page still busy with an older frame gets only the newest
                    page.wake.set()

    def _state_changed(self) -> None:
        self._state_posted = False  # before reading the key: a change after this posts again
        statuses, current, pending = self._state_key
        self._state_text = encode({
            "event": "state",
            "statuses": "".join(STATUS_LETTERS[status.name] for status in statuses),
            "running": None if current is None else {"id": current.id, **current.describe()},
            "queued": [{"id": instruction.id, **instruction.describe()} for instruction in pending],
        })
        for page in self._pages.values():
            if page.authenticated:
                self._queue_text(page, self._state_text)

    def _queue_text(self, page: _Page, text: str) -> None:
        if page.closing:
            return
        if len(page.texts) >= MAX_WAITING_MESSAGES:
            print(f"executive run: dropped {page.name}: the page reads nothing", file=sys.stderr)
            page.closing = True
        else:
            page.texts.append(text)
        page.wake.set()

    def _hello(self, page: _Page) -> str:
        return encode({
            "event": "console", "client": page.name, "auth_required": not page.authenticated,
            "categories": list(self.stack.categories) if self.stack.detector is not None else [],
            "detector_error": self.stack.detector_error, "image_size": list(self.stack.image_size),
            "tree": self._layout,
        })

    def _welcome(self, page: _Page) -> None:
        """What a page gets once it may drive the arm: the state, the recent events, the newest frame."""
        if self._state_text is not None:
            self._queue_text(page, self._state_text)
        self._queue_text(page, encode({"event": "history", "events": [json.loads(text) for text in self._recent]}))
        page.frame = self._last_frame
        page.wake.set()

    @web.middleware
    async def _same_machine_only(self, request: web.Request, handler):
        """On loopback, a request must name a loopback host: a web site whose name was made to point at
        127.0.0.1 (DNS rebinding) gets nothing from the browser that visits it."""
        if not is_loopback((request.url.host or "").strip("[]")):
            return web.Response(status=403, text="the console answers requests to a loopback address only")
        return await handler(request)

    async def _socket(self, request: web.Request) -> web.StreamResponse:
        # A browser lets any page it shows open a websocket anywhere; only the console's own page may drive the arm.
        origin = request.headers.get("Origin")
        if origin is not None and urlsplit(origin).netloc.lower() != request.host.lower():
            return web.Response(status=403, text="only the console's own page may open its websocket")
        if len(self._pages) >= self.max_clients:
            return web.Response(status=503, text=f"the executive serves at most {self.max_clients} pages at once")
        websocket = web.WebSocketResponse(heartbeat=30.0, max_msg_size=16 * MAX_LINE_LENGTH)
        await websocket.prepare(request)
        page = _Page(f"ui-{next(self._ids)}", websocket, authenticated=self.token is None)
        self._pages[page.name] = page
        self.pages = len(self._pages)
        sender = asyncio.create_task(self._send_to(page))
        self._queue_text(page, self._hello(page))
        if page.authenticated:
            self._register(page)
        try:
            async for message in websocket:
                if message.type != WSMsgType.TEXT or page.closing:
                    continue  # a page sends lines only; one being closed (refused, or after quit) is not heard
                lines = page.reader.feed(message.data.encode("utf-8") + b"\n")
                if not page.authenticated and lines and not self._authenticate(page, lines.pop(0)):
                    continue  # its sender closes it once the refusal has gone out
                self.runner.submit_lines(lines, page.name)
        finally:
            del self._pages[page.name]
            self.pages = len(self._pages)
            if page.registered:
                self.runner.disconnect(page.name)
            sender.cancel()
        return websocket

    def _register(self, page: _Page) -> None:
        page.registered = True
        self.runner.connect(page.name, lambda event: self._post(lambda: self._queue_text(page, self._text(event))),
                            lambda: self._post(self._close_when_sent, page))
        self._welcome(page)

    def _authenticate(self, page: _Page, line: bytes) -> bool:
        ack = auth_ack(line, self.token)
        accepted = ack["accepted"]
        if not accepted:
            print(f"executive run: refused page {page.name} ({ack['message']})", file=sys.stderr)
        self._queue_text(page, encode(ack))
        if accepted:
            page.authenticated = True
            self._register(page)
        else:
            self._close_when_sent(page)
        return accepted

    def _close_when_sent(self, page: _Page) -> None:
        page.closing = True
        page.wake.set()

    async def _send_to(self, page: _Page) -> None:
        try:
            while True:
                await page.wake.wait()
                page.wake.clear()
                while page.texts:
                    await page.socket.send_str(page.texts.popleft())
                if page.frame is not None:
                    frame, page.frame = page.frame, None
                    await page.socket.send_bytes(frame)
                if page.closing and not page.texts:
                    await page.socket.close()
                    return
        except (ConnectionError, RuntimeError):
            pass  # the page went away; its handler unregisters it


def ui_socket(text: str, token: bytes | None) -> socket.socket:
    """The listening socket of ``--ui [HOST:]PORT``; UserError when the value is malformed, the port cannot be
    had, or the address is off loopback without a token."""
    host, port = guarded_address(text, "--ui", token, asks="the page asks for it", verb="serve")
    return listening_socket(host, port, "--ui")

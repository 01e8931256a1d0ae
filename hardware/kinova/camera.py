"""An RGB-D camera through the standard ROS image topics, placed by the hand-eye calibration.

Three topics of any ROS RGB-D driver: colour ``sensor_msgs/Image`` (rgb8,
bgr8, rgba8 or bgra8), depth ``sensor_msgs/Image`` registered to the colour
image (16UC1 millimetres or 32FC1 metres; 0 or NaN = no reading) and the
colour ``sensor_msgs/CameraInfo`` (its K). The defaults are realsense2_camera's
with ``align_depth:=true``.

Images are captured on demand. rosbridge sends image data as base64 JSON
(roslibpy decodes neither CBOR nor PNG), so a 640x480 colour and depth pair is
about 2 MB: streamed continuously at 5 Hz that is 80 Mbit/s, enough on Wi-Fi
to delay the pings into a spurious connection loss. ``capture()`` therefore
subscribes to the two image topics only when a frame is wanted, and
unsubscribes as soon as it holds a colour and a depth image taken within
``max_skew_s`` of each other (by their header stamps: the two come from
different sensors, each with its own stamp). It returns None until then; the
caller polls. Its stamp is the local arrival time (the Robot's clock); its
``T_base_camera`` comes from the calibration file, not from ROS tf.
"""
from __future__ import annotations

import base64
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from hardware.errors import HardwareError, HardwareReason
from hardware.kinova.bridge import Bridge
from hardware.kinova.units import seconds_from_ros
from hardware.types import RGBDFrame

COLOUR_ENCODINGS = {"rgb8": (3, False), "rgba8": (4, False), "bgr8": (3, True), "bgra8": (4, True)}  # channels, BGR order
DEPTH_ENCODINGS = {"16UC1": (np.uint16, 0.001), "mono16": (np.uint16, 0.001), "32FC1": (np.float32, 1.0)}


@dataclass(frozen=True)
class CameraTopics:
    colour: str = "/camera/color/image_raw"
    depth: str = "/camera/aligned_depth_to_color/image_raw"
    info: str = "/camera/color/camera_info"


def _image_bytes(msg: dict, topic: str) -> bytes:
    data = msg.get("data", "")
    if isinstance(data, str):
        return base64.b64decode(data)
    return bytes(bytearray(data))  # a bridge configured to send arrays of numbers


def _rows(msg: dict, topic: str, bytes_per_pixel: int) -> np.ndarray:
    """The image bytes as (height, width * bytes_per_pixel), row padding (``step``) removed."""
    height, width, step = int(msg["height"]), int(msg["width"]), int(msg["step"])
    raw = np.frombuffer(_image_bytes(msg, topic), dtype=np.uint8)
    if step < width * bytes_per_pixel or raw.size < height * step:
        raise HardwareError(HardwareReason.BAD_IMAGE, f"{topic}: {raw.size} bytes do not hold a {width}x{height} image with step {step}")
    return raw[: height * step].reshape(height, step)[:, : width * bytes_per_pixel]


def decode_colour(msg: dict, topic: str) -> np.ndarray:
    """HxWx3 uint8 RGB of a colour sensor_msgs/Image."""
    encoding = msg.get("encoding", "")
    if encoding not in COLOUR_ENCODINGS:
        raise HardwareError(HardwareReason.BAD_IMAGE, f"{topic}: colour encoding {encoding!r} is not one of {', '.join(COLOUR_ENCODINGS)}")
    channels, bgr = COLOUR_ENCODINGS[encoding]
    pixels = _rows(msg, topic, channels).reshape(int(msg["height"]), int(msg["width"]), channels)[:, :, :3]
    return np.ascontiguousarray(pixels[:, :, ::-1] if bgr else pixels)


def decode_depth(msg: dict, topic: str) -> np.ndarray:
    """HxW float32 metres of a depth sensor_msgs/Image."""
    encoding = msg.get("encoding", "")
    if encoding not in DEPTH_ENCODINGS:
        raise HardwareError(HardwareReason.BAD_IMAGE, f"{topic}: depth encoding {encoding!r} is not one of {', '.join(DEPTH_ENCODINGS)}")
    dtype, scale = DEPTH_ENCODINGS[encoding]
    dtype = np.dtype(dtype).newbyteorder(">" if msg.get("is_bigendian") else "<")
    rows = _rows(msg, topic, dtype.itemsize)
    values = np.ascontiguousarray(rows).view(dtype).reshape(int(msg["height"]), int(msg["width"]))
    return (values.astype(np.float32) * np.float32(scale)).astype(np.float32)


class RosCamera:
    """Implements hardware.interfaces.Camera over rosbridge, capturing on demand."""

    HISTORY = 4  # images kept per topic while a frame is wanted, to pair by stamp

    def __init__(self, bridge: Bridge, T_base_camera: np.ndarray, topics: CameraTopics = CameraTopics(),
                 max_skew_s: float = 0.05, max_wait_s: float = 3.0):
        self.T_base_camera = np.asarray(T_base_camera, dtype=float).copy()
        self.topics = topics
        self.max_skew_s = max_skew_s
        self.max_wait_s = max_wait_s
        self._bridge = bridge
        self._lock = threading.Lock()
        self._wanted_since: float | None = None  # when the image topics were subscribed for the frame wanted now
        self._colour: deque = deque(maxlen=self.HISTORY)  # (message, arrival time)
        self._depth: deque = deque(maxlen=self.HISTORY)
        self.K: np.ndarray | None = None
        self.image_size: tuple[int, int] | None = None  # (width, height) from the camera info
        bridge.subscribe(topics.info, "sensor_msgs/CameraInfo", self._on_info, throttle_ms=1000)

    def _on_colour(self, msg: dict) -> None:
        with self._lock:
            self._colour.append((msg, time.monotonic()))

    def _on_depth(self, msg: dict) -> None:
        with self._lock:
            self._depth.append((msg, time.monotonic()))

    def _on_info(self, msg: dict) -> None:
        K = msg.get("K", msg.get("k"))  # ROS 1 / ROS 2 field names
        try:
            K = np.array(K, dtype=float).reshape(3, 3)
            size = (int(msg["width"]), int(msg["height"]))
        except (KeyError, TypeError, ValueError):
            return
        if np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0:
            with self._lock:
                self.K, self.image_size = K, size

    # The bridge's subscribe / unsubscribe take roslibpy's event-emitter lock, which its thread holds while it
    # runs _on_colour / _on_depth: they are called without holding self._lock.
    def _start_images(self) -> None:
        self._stop_images()  # whatever is left of an earlier request
        try:
            self._bridge.subscribe(self.topics.colour, "sensor_msgs/Image", self._on_colour)
            self._bridge.subscribe(self.topics.depth, "sensor_msgs/Image", self._on_depth)
        except HardwareError:
            pass  # disconnected: the bridge subscribes again when it is back

    def _stop_images(self) -> None:
        self._bridge.unsubscribe(self.topics.colour, self._on_colour)
        self._bridge.unsubscribe(self.topics.depth, self._on_depth)

    def _matching_pair(self) -> tuple[dict, dict, float] | None:
        """The newest colour image with a depth image within max_skew_s, and the later arrival; caller holds the lock."""
        best = None
        for colour, colour_at in self._colour:
            for depth, depth_at in self._depth:
                try:
                    skew = abs(seconds_from_ros(colour["header"]["stamp"]) - seconds_from_ros(depth["header"]["stamp"]))
                except (KeyError, TypeError, ValueError):
                    raise HardwareError(HardwareReason.BAD_IMAGE, f"{self.topics.colour} / {self.topics.depth}: "
                                                                  f"image without a header stamp") from None
                if skew <= self.max_skew_s and (best is None or colour_at >= best[2]):
                    best = (colour, depth, max(colour_at, depth_at))
        return best

    def capture(self) -> RGBDFrame | None:
        """A frame taken after the first call that wanted it, or None while its images are on their way."""
        now = time.monotonic()
        with self._lock:
            requested = self._wanted_since
            pair = self._matching_pair() if requested is not None else None
            stale = requested is not None and pair is None and now - requested > self.max_wait_s
            if requested is None or pair is not None or stale:
                self._colour.clear()
                self._depth.clear()
                self._wanted_since = None if pair is not None else now
            K = self.K
        if pair is None:
            if requested is None or stale:  # stale: unanswered for max_wait_s (a camera restart): subscribe afresh
                self._start_images()
            return None
        self._stop_images()
        if K is None:
            return None
        colour, depth, arrived = pair
        rgb = decode_colour(colour, self.topics.colour)
        metres = decode_depth(depth, self.topics.depth)
        if metres.shape != rgb.shape[:2]:
            raise HardwareError(HardwareReason.BAD_IMAGE, f"depth {metres.shape[1]}x{metres.shape[0]} on {self.topics.depth} is not registered to "
                                             f"colour {rgb.shape[1]}x{rgb.shape[0]} on {self.topics.colour}: publish aligned depth "
                                             f"(realsense2_camera align_depth:=true)")
        return RGBDFrame(rgb=rgb, depth=metres, K=K.copy(), T_base_camera=self.T_base_camera.copy(), stamp=arrived)

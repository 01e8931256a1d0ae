"""The top-down RGB-D camera: pybullet's software renderer plus a consumer-sensor depth noise model.

The image comes from ``getCameraImage`` with ER_TINY_RENDERER (CPU only). The
depth buffer is linearised to metres along the optical axis. Noise (seeded,
on by default): Gaussian with a standard deviation that grows with the square
of the distance (``depth_noise_sigma_at_1m`` at 1 m), plus a small fraction of
pixels with no reading (depth 0), as structured-light and stereo sensors give.
K follows from the vertical field of view (square pixels, principal point at
the image centre as the renderer rasterises it); T_base_camera is in the OpenCV optical convention (x right,
y down, z forward).
"""
from __future__ import annotations

import math

import numpy as np
import pybullet

from hardware.robot_description import load_description
from hardware.types import RGBDFrame

GL_TO_CV = np.diag([1.0, -1.0, -1.0, 1.0])  # OpenGL camera (y up, z backwards) -> OpenCV optical frame


class SimCamera:
    """Renders the workcell from the configured pose; implements hardware.interfaces.Camera."""

    def __init__(self, world, size: tuple[int, int] | None = None, noise: bool = True, seed: int = 0,
                 position=None, look_at=None, up=None, vertical_fov_deg: float | None = None,
                 light: dict | None = None, depth_model=None):
        """``light``: getCameraImage light arguments (TinyRenderer's defaults when None); ``depth_model``: a
        sensor model with ``apply(depth, rgb, f_px, rng)`` (hardware.sim.depth_sensor) used instead of the
        configured Gaussian noise; ``noise=False`` gives the renderer's exact depth with either."""
        cfg = load_description().config["camera"]
        self._world = world
        self.width, self.height = (int(cfg["width"]), int(cfg["height"])) if size is None else (int(size[0]), int(size[1]))
        if self.width < 8 or self.height < 8:
            raise ValueError(f"camera size {self.width}x{self.height} is too small: use at least 8x8 pixels")
        self.position = np.array(cfg["position"] if position is None else position, dtype=float)
        self.look_at = np.array(cfg["look_at"] if look_at is None else look_at, dtype=float)
        self.up = np.array(cfg["up"] if up is None else up, dtype=float)
        self.vertical_fov = math.radians(float(cfg["vertical_fov_deg"] if vertical_fov_deg is None else vertical_fov_deg))
        self.near, self.far = float(cfg["near"]), float(cfg["far"])
        self.noise = noise
        self.sigma_at_1m = float(cfg["depth_noise_sigma_at_1m"])
        self.hole_fraction = float(cfg["depth_hole_fraction"])
        self._rng = np.random.default_rng([seed, 7])
        self.light = dict(light or {})
        self.depth_model = depth_model
        self._view = pybullet.computeViewMatrix(list(self.position), list(self.look_at), list(self.up))
        self._projection = pybullet.computeProjectionMatrixFOV(math.degrees(self.vertical_fov), self.width / self.height,
                                                                self.near, self.far)
        view = np.array(self._view, dtype=float).reshape(4, 4).T  # pybullet gives column-major
        self.T_base_camera = np.linalg.inv(GL_TO_CV @ view)
        fy = (self.height / 2.0) / math.tan(self.vertical_fov / 2.0)
        # Principal point measured on TinyRenderer's rasterisation (it samples at integer pixel positions in its
        # bottom-up rows): projected box corners land on the rendered ones to within 0.1 px with these values.
        self.K = np.array([[fy, 0.0, self.width / 2.0], [0.0, fy, self.height / 2.0 - 1.0], [0.0, 0.0, 1.0]])
        self._cache_step = -1
        self._cache: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def render(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Noise-free (rgb HxWx3 uint8, depth HxW float32 m, body-id mask HxW int) of the current physics state."""
        if self._cache_step != self._world.steps:
            _, _, rgba, zbuffer, seg = pybullet.getCameraImage(
                self.width, self.height, self._view, self._projection, renderer=pybullet.ER_TINY_RENDERER,
                shadow=0, physicsClientId=self._world.client, **self.light)
            rgb = np.asarray(rgba, dtype=np.uint8).reshape(self.height, self.width, 4)[:, :, :3].copy()
            z = np.asarray(zbuffer, dtype=np.float64).reshape(self.height, self.width)
            depth = self.far * self.near / (self.far - (self.far - self.near) * z)
            depth[z >= 1.0] = 0.0  # nothing within range
            mask = np.asarray(seg, dtype=np.int64).reshape(self.height, self.width)
            self._cache = (rgb, depth.astype(np.float32), mask)
            self._cache_step = self._world.steps
        rgb, depth, mask = self._cache
        return rgb.copy(), depth.copy(), mask.copy()

    def add_noise(self, depth: np.ndarray) -> np.ndarray:
        sigma = self.sigma_at_1m * depth.astype(np.float64) ** 2
        noisy = depth + self._rng.standard_normal(depth.shape) * sigma
        holes = self._rng.random(depth.shape) < self.hole_fraction
        noisy[holes | (depth <= 0.0)] = 0.0
        return noisy.astype(np.float32)

    def peek(self) -> RGBDFrame:
        """The frame the next ``capture`` returns, noise included, without drawing that noise: an evaluation
        judges what the camera sees without changing the frames the robot's cycle then captures."""
        state = self._rng.bit_generator.state
        try:
            return self.capture()
        finally:
            self._rng.bit_generator.state = state

    def capture(self) -> RGBDFrame:
        rgb, depth, _ = self.render()
        if self.noise:
            depth = (self.add_noise(depth) if self.depth_model is None
                     else self.depth_model.apply(depth, rgb, float(self.K[1, 1]), self._rng))
        return RGBDFrame(rgb=rgb, depth=depth, K=self.K.copy(), T_base_camera=self.T_base_camera.copy(),
                         stamp=self._world.now())

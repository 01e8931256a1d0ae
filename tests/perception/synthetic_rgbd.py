"""Synthetic RGB-D frames for the segmentation tests, made without the simulator.

``render`` ray-casts upright boxes and cylinders on the table z = 0 for the workcell's top-down camera,
with seeded depth noise and holes: side walls, occlusions and perspective as a real camera sees them.
``height_field_frame`` makes a frame from a height map, each pixel straight at its given height above
the table: for a rule's test that needs exact heights rather than a realistic view.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hardware.types import RGBDFrame

WIDTH, HEIGHT = 640, 480
CAMERA_POSITION = np.array([0.0, -0.45, 0.75])


@dataclass(frozen=True)
class Solid:
    """An upright box (half sizes a, b, yaw) or cylinder (radius a) standing on z = bottom."""

    kind: str
    centre: tuple[float, float]
    a: float
    b: float
    bottom: float
    top: float
    colour: tuple[int, int, int]
    yaw: float = 0.0


def camera() -> tuple[np.ndarray, np.ndarray]:
    f = (HEIGHT / 2) / np.tan(np.radians(45.0) / 2)
    K = np.array([[f, 0, WIDTH / 2], [0, f, HEIGHT / 2], [0, 0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = np.diag([-1.0, 1.0, -1.0])  # optical x = -x_base, y = +y_base, z = down (jaco2.toml's up = -y)
    T[:3, 3] = CAMERA_POSITION
    return K, T


def _hit(solid: Solid, origin: np.ndarray, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ray parameter of the first hit (inf for a miss) and whether that hit is on the top face."""
    c, s = np.cos(solid.yaw), np.sin(solid.yaw)
    o = origin - np.array([solid.centre[0], solid.centre[1], 0.0])
    ox, oy = c * o[0] + s * o[1], -s * o[0] + c * o[1]
    dx, dy = c * rays[:, 0] + s * rays[:, 1], -s * rays[:, 0] + c * rays[:, 1]
    dz = rays[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        tz0, tz1 = (solid.top - o[2]) / dz, (solid.bottom - o[2]) / dz
        z_near, z_far = np.minimum(tz0, tz1), np.maximum(tz0, tz1)
        if solid.kind == "box":
            tx0, tx1 = (-solid.a - ox) / dx, (solid.a - ox) / dx
            ty0, ty1 = (-solid.b - oy) / dy, (solid.b - oy) / dy
            side_near = np.maximum(np.minimum(tx0, tx1), np.minimum(ty0, ty1))
            side_far = np.minimum(np.maximum(tx0, tx1), np.maximum(ty0, ty1))
        else:
            qa = dx**2 + dy**2
            qb = 2 * (ox * dx + oy * dy)
            qc = ox**2 + oy**2 - solid.a**2
            disc = qb**2 - 4 * qa * qc
            root = np.sqrt(np.where(disc >= 0, disc, np.nan))
            side_near, side_far = (-qb - root) / (2 * qa), (-qb + root) / (2 * qa)
    near = np.maximum(z_near, side_near)
    far = np.minimum(z_far, side_far)
    hit = np.isfinite(near) & (near <= far) & (near > 0)
    return np.where(hit, near, np.inf), z_near >= side_near


def render(solids: list[Solid], seed: int, noise: bool = True) -> tuple[RGBDFrame, np.ndarray]:
    """Frame and ground-truth ids (-1 table) of the solids on a grey table."""
    rng = np.random.default_rng(seed)
    K, T = camera()
    u, v = np.meshgrid(np.arange(WIDTH), np.arange(HEIGHT))
    rays_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u, float)], -1).reshape(-1, 3)
    rays = rays_cam @ T[:3, :3].T
    t_best = -CAMERA_POSITION[2] / rays[:, 2]  # the table plane z = 0
    ids = np.full(t_best.shape, -1)
    top = np.zeros(t_best.shape, bool)
    for k, solid in enumerate(solids):
        t, on_top = _hit(solid, CAMERA_POSITION, rays)
        closer = t < t_best
        t_best[closer], ids[closer], top[closer] = t[closer], k, on_top[closer]
    depth = (t_best * rays_cam[:, 2]).reshape(HEIGHT, WIDTH).astype(np.float32)
    palette = np.array([s.colour for s in solids] + [(128, 124, 118)], float)
    shade = np.where(top | (ids < 0), 1.0, 0.75)
    rgb = palette[ids] * shade[:, None] + rng.normal(0, 3, (ids.size, 3))
    rgb = np.clip(rgb, 0, 255).astype(np.uint8).reshape(HEIGHT, WIDTH, 3)
    if noise:
        depth += rng.normal(0, 0.002, depth.shape).astype(np.float32) * depth**2
        depth[rng.random(depth.shape) < 0.002] = 0.0
    return RGBDFrame(rgb=rgb, depth=depth, K=K, T_base_camera=T, stamp=0.0), ids.reshape(HEIGHT, WIDTH)


def project(x: float, y: float, z: float) -> tuple[float, float]:
    K, T = camera()
    p = T[:3, :3].T @ (np.array([x, y, z]) - T[:3, 3])
    return K[0, 0] * p[0] / p[2] + K[0, 2], K[1, 1] * p[1] / p[2] + K[1, 2]


FIELD_CAMERA_HEIGHT = 0.7  # m above the table


def height_field_frame(heights: np.ndarray, rgb: np.ndarray, focal: float = 200.0) -> RGBDFrame:
    """The frame of a camera ``FIELD_CAMERA_HEIGHT`` above the table, looking straight down, in which pixel
    (i, j) lies ``heights[i, j]`` m above the table (NaN: no depth reading) and has colour ``rgb[i, j]``."""
    rows, cols = heights.shape
    K = np.array([[focal, 0.0, cols / 2], [0.0, focal, rows / 2], [0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])  # optical z down: a point's height is the camera's less its depth
    T[2, 3] = FIELD_CAMERA_HEIGHT
    depth = np.where(np.isfinite(heights), FIELD_CAMERA_HEIGHT - heights, 0.0).astype(np.float32)
    return RGBDFrame(rgb=np.ascontiguousarray(rgb, dtype=np.uint8), depth=depth, K=K, T_base_camera=T, stamp=0.0)


TABLE_GREY = (128, 124, 118)


def empty_table(rows: int = 120, cols: int = 160) -> tuple[np.ndarray, np.ndarray]:
    """Heights (all 0) and colours (table grey) of a bare table, to draw a height field's objects on."""
    return np.zeros((rows, cols)), np.full((rows, cols, 3), TABLE_GREY, np.uint8)

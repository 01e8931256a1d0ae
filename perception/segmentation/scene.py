"""Scene preparation: from a camera frame to the per-frame working arrays every later stage reads.

The depth is subsampled to the working resolution and denoised, each pixel's height above the
support plane is found (the table z = 0 of the robot base frame when the camera pose says where it
is and the depth agrees, else a RANSAC plane fitted to the depth), the foreground is what stands above
the depth noise, and the pixel graph over the foreground is cut into parts (``parts.build_graph``).

The geometry helpers (rays, plane coordinates, denoising) live here because the finishing stage
repeats them at camera resolution, on the camera's own depth, to trim the mask's outline.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from hardware.types import RGBDFrame
from perception.errors import PerceptionError, PerceptionReason
from perception.segmentation.inputs import SegmentationParams
from perception.segmentation.parts import Parts, build_graph


@dataclass
class Scene:
    """Per-frame working arrays at the reduced resolution."""

    depth: np.ndarray
    valid: np.ndarray
    height: np.ndarray
    foreground: np.ndarray
    link_x: np.ndarray
    link_y: np.ndarray
    parts: Parts
    T_plane_camera: np.ndarray
    ray_x: np.ndarray
    ray_y: np.ndarray
    scale: int


def prepare(frame: RGBDFrame, params: SegmentationParams) -> Scene:
    s = params.scale
    depth = denoised_depth(subsample(np.asarray(frame.depth, dtype=np.float32), s), params)
    valid = np.isfinite(depth)
    # The working pixel (j, i) is the camera pixel (s*j, s*i).
    ray_x, ray_y = unit_rays(frame.K, np.arange(depth.shape[1]) * s, np.arange(depth.shape[0]) * s)
    T_plane_camera, h = support_plane(frame.T_base_camera, depth, valid, ray_x, ray_y, params)
    foreground = h > params.foreground_height  # NaN compares False: no depth, no foreground
    link_x, link_y, parts = build_graph(h, foreground, subsample(np.asarray(frame.rgb), s), params)
    return Scene(depth, valid, h, foreground, link_x, link_y, parts, T_plane_camera, ray_x, ray_y, s)


def support_plane(
    T_base_camera, depth: np.ndarray, valid: np.ndarray, ray_x: np.ndarray, ray_y: np.ndarray, params: SegmentationParams
) -> tuple[np.ndarray, np.ndarray]:
    """T_plane_camera of the plane the objects stand on, and every pixel's height above it.

    ``params.plane`` "known" insists on the table z = 0 of ``T_base_camera``; "auto" takes it only when
    enough of the depth lies on it (a dataset image comes with a made-up pose) and fits a plane otherwise.
    """
    T_plane_camera = None
    if params.plane in ("auto", "known"):
        T_plane_camera = known_plane(T_base_camera)
        if T_plane_camera is None and params.plane == "known":
            raise PerceptionError(
                PerceptionReason.NO_PLANE, "frame.T_base_camera is not a finite rigid pose: cannot use the table plane z = 0"
            )
    if T_plane_camera is not None:
        h = plane_coordinate(T_plane_camera, 2, depth, ray_x, ray_y)
        if params.plane == "auto":
            support = np.count_nonzero(np.abs(h) < params.plane_tolerance) / max(1, np.count_nonzero(valid))
            if support < params.plane_min_support:
                T_plane_camera = None
    if T_plane_camera is None:
        T_plane_camera = fit_plane(depth, valid, ray_x, ray_y, params)
        h = plane_coordinate(T_plane_camera, 2, depth, ray_x, ray_y)
    return T_plane_camera, h


def fit_plane(depth, valid, ray_x, ray_y, params: SegmentationParams) -> np.ndarray:
    """T_plane_camera of the dominant plane (z up towards the camera), by RANSAC on the depth points."""
    rows, cols = np.nonzero(valid)
    if rows.size < 3:
        raise PerceptionError(PerceptionReason.NO_PLANE, "frame.depth has fewer than 3 valid pixels: cannot fit a support plane")
    rng = np.random.default_rng(0)  # the same frame always gives the same plane
    pick = rng.choice(rows.size, size=min(params.ransac_samples, rows.size), replace=False)
    r, c = rows[pick], cols[pick]
    z = depth[r, c].astype(np.float64)
    pts = np.stack([ray_x[c] * z, ray_y[r] * z, z], axis=1)
    triples = rng.integers(0, len(pts), size=(params.ransac_iterations, 3))
    a, b, d = pts[triples[:, 0]], pts[triples[:, 1]], pts[triples[:, 2]]
    normals = np.cross(b - a, d - a)
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-9
    if not np.any(ok):
        raise PerceptionError(PerceptionReason.NO_PLANE, "frame.depth points are collinear: cannot fit a support plane")
    normals, a = normals[ok] / norms[ok, None], a[ok]
    offsets = -np.einsum("ij,ij->i", normals, a)
    inliers = np.abs(pts @ normals.T + offsets) < params.plane_tolerance
    best = int(np.argmax(inliers.sum(axis=0)))
    sel = pts[inliers[:, best]]
    centre = sel.mean(axis=0)
    normal = np.linalg.svd(sel - centre, full_matrices=False)[2][2]
    if normal @ -centre < 0:  # the plane's z axis points towards the camera (the origin)
        normal = -normal
    x_axis = np.cross([0.0, 1.0, 0.0], normal)
    if np.linalg.norm(x_axis) < 1e-6:
        x_axis = np.cross([1.0, 0.0, 0.0], normal)
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(normal, x_axis)
    R_camera_plane = np.stack([x_axis, y_axis, normal], axis=1)
    T = np.eye(4)
    T[:3, :3] = R_camera_plane.T
    T[:3, 3] = -R_camera_plane.T @ centre
    return T


def known_plane(T_base_camera) -> np.ndarray | None:
    """T_base_camera itself when it is a finite rigid pose with the camera above the table z = 0."""
    if T_base_camera is None:
        return None
    T = np.asarray(T_base_camera, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return None
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or T[2, 3] <= 0:
        return None
    return T


def plane_coordinate(T_plane_camera: np.ndarray, axis: int, depth, ray_x, ray_y) -> np.ndarray:
    """One coordinate (0 x, 1 y, 2 height) in the plane frame of every pixel of ``depth``."""
    R, t = T_plane_camera[:3, :3], T_plane_camera[:3, 3]
    per_unit_depth = (
        np.float32(R[axis, 0]) * ray_x[None, :] + np.float32(R[axis, 1]) * ray_y[:, None] + np.float32(R[axis, 2])
    )
    return depth * per_unit_depth + np.float32(t[axis])


def denoised_depth(depth: np.ndarray, params: SegmentationParams) -> np.ndarray:
    """float32 depth with sparse holes on one surface filled (``filled_sparse_holes``) and a 3x3 median
    (removes single-pixel spikes but keeps depth steps sharp); pixels without a reading are NaN."""
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)
    depth = cv2.medianBlur(filled_sparse_holes(depth, params), 3)
    depth[depth <= 0] = np.nan
    return depth


def unit_rays(K, us: np.ndarray, vs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x / z of camera columns ``us`` and y / z of rows ``vs``: the rays at unit depth."""
    K = np.asarray(K, dtype=np.float64)
    return ((us - K[0, 2]) / K[0, 0]).astype(np.float32), ((vs - K[1, 2]) / K[1, 1]).astype(np.float32)


def subsample(image: np.ndarray, s: int) -> np.ndarray:
    """image[::s, ::s] as a contiguous array (camera pixel (s*j, s*i) becomes working pixel (j, i))."""
    if s == 1:
        return np.ascontiguousarray(image)
    height, width = image.shape[:2]
    if height % s == 0 and width % s == 0:
        # Nearest-neighbour resizing by an exact 1/s picks the same pixels, faster than a strided copy.
        return cv2.resize(image, (width // s, height // s), interpolation=cv2.INTER_NEAREST)
    return np.ascontiguousarray(image[::s, ::s])


def filled_sparse_holes(depth: np.ndarray, params: SegmentationParams) -> np.ndarray:
    """``depth`` (float32, 0 = no reading) with each missing reading set to the mean of the valid ones
    within ``hole_fill_radius`` px, where at least ``hole_fill_readings`` lie on one surface (spread below
    ``hole_fill_spread``).

    A stereo sensor loses most readings on a dark surface (too little texture for its IR pattern), leaving
    a scatter of valid ones; a 3x3 median of such a surface is a hole, and the object would vanish from the
    foreground. A hole across an object's edge, such as the stereo shadow beside it, stays a hole."""
    rows, cols = np.nonzero(depth <= 0)
    if rows.size == 0:
        return depth
    # Only the holes' neighbourhoods are read: a few per cent of the image, cheaper than filtering all of it.
    offsets = np.arange(-params.hole_fill_radius, params.hole_fill_radius + 1)
    height, width = depth.shape
    around_rows = np.clip(rows[:, None, None] + offsets[None, :, None], 0, height - 1)
    around_cols = np.clip(cols[:, None, None] + offsets[None, None, :], 0, width - 1)
    around = depth[around_rows, around_cols].reshape(rows.size, -1)  # at the border, edge pixels repeat
    valid = around > 0
    count = valid.sum(axis=1)
    farthest = around.max(axis=1)
    nearest = np.where(valid, around, np.float32(np.inf)).min(axis=1)
    fill = (count >= params.hole_fill_readings) & (farthest - nearest < params.hole_fill_spread)
    out = depth.copy()
    out[rows[fill], cols[fill]] = around[fill].sum(axis=1) / count[fill]
    return out

"""Raw GR-ConvNet output -> grasp maps in camera pixels, and grasp peaks as ranked ``Grasp2D`` candidates.

Conventions at the network boundary (kept compatible with the original code and
its checkpoints):

- angle channels hold cos(2a) and sin(2a) where a is counter-clockwise in the
  image (y up); the project's angle runs from +u towards +v (y down), so
  theta = -a. Both are wrapped to (-pi/2, pi/2].
- the width channel holds opening / ``width_scale_px`` (net pixels). The
  original training code clips widths to [0, 112] px at 224 px and divides by
  112 (``output_size / 2``), but its post-processing multiplies by 150 (the
  GG-CNN value for 300 px inputs), which overstates widths by 150 / 112 = 1.34x.
  The default here is 112, the factor the labels were made with; pass 150 to
  reproduce the original demo numbers.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from perception.preprocess import CropTransform
from perception.types import Grasp2D, GraspMaps

WIDTH_SCALE_PX = 112.0  # net px of opening that the width channel's 1.0 stands for (see module docstring)


@dataclass(frozen=True)
class PostprocessParams:
    """Smoothing (Gaussian sigmas in net px, as the original: 2 on quality and angle, 1 on width) and width scale."""

    quality_sigma: float = 2.0
    angle_sigma: float = 2.0
    width_sigma: float = 1.0
    width_scale_px: float = WIDTH_SCALE_PX


@dataclass(frozen=True)
class NetMaps:
    """Post-processed maps at network resolution: quality [0, 1], angle rad (project convention), width net px."""

    quality: np.ndarray
    angle: np.ndarray
    width: np.ndarray


def wrap_angle(theta):
    """Angle(s) wrapped to (-pi/2, pi/2] (a grasp is symmetric under a half turn)."""
    wrapped = np.pi / 2 - np.mod(np.pi / 2 - np.asarray(theta, dtype=np.float64), np.pi)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def _blur(img: np.ndarray, sigma: float) -> np.ndarray:
    if sigma <= 0:
        return img
    # BORDER_REPLICATE = scipy/skimage "nearest", what the original used.
    return cv2.GaussianBlur(img, (0, 0), sigma, borderType=cv2.BORDER_REPLICATE)


def postprocess_net_output(raw: np.ndarray, params: PostprocessParams = PostprocessParams()) -> NetMaps:
    """Smoothed maps from the network's 4xHxW output (quality, cos 2a, sin 2a, width).

    The angle is 0.5 * atan2(sin, cos) of the *smoothed* sin and cos channels:
    smoothing the doubled-angle vector instead of the angle itself (as the
    original does) avoids averaging +89 and -89 degrees into 0.
    """
    quality = np.clip(_blur(np.ascontiguousarray(raw[0], dtype=np.float32), params.quality_sigma), 0.0, 1.0)
    cos2 = _blur(np.ascontiguousarray(raw[1], dtype=np.float32), params.angle_sigma)
    sin2 = _blur(np.ascontiguousarray(raw[2], dtype=np.float32), params.angle_sigma)
    angle = wrap_angle(-0.5 * np.arctan2(sin2, cos2)).astype(np.float32)
    width = np.maximum(_blur(np.ascontiguousarray(raw[3], dtype=np.float32) * params.width_scale_px,
                             params.width_sigma), 0.0)
    return NetMaps(quality.astype(np.float32), angle, width.astype(np.float32))


def net_targets(angle, width_px, params: PostprocessParams = PostprocessParams()):
    """Training targets (cos 2a, sin 2a, width label) for project-convention angles and widths in net px.

    The inverse of :func:`postprocess_net_output`, so a network trained on
    these targets reads back correctly (and matches the reference checkpoint).
    """
    a = -np.asarray(angle, dtype=np.float32)
    width_label = np.clip(np.asarray(width_px, dtype=np.float32), 0.0, params.width_scale_px) / params.width_scale_px
    return np.cos(2 * a), np.sin(2 * a), width_label


def maps_to_camera(net: NetMaps, crop: CropTransform) -> GraspMaps:
    """Network-resolution maps pasted into camera-size maps (zero quality outside the crop), width in camera px."""
    h, w = crop.image_shape
    quality = np.zeros((h, w), dtype=np.float32)
    angle = np.zeros((h, w), dtype=np.float32)
    width = np.zeros((h, w), dtype=np.float32)
    rows, cols = crop.camera_slices
    if crop.size == crop.out_size:
        quality[rows, cols], angle[rows, cols], width[rows, cols] = net.quality, net.angle, net.width
    else:
        size = (crop.size, crop.size)
        quality[rows, cols] = cv2.resize(net.quality, size, interpolation=cv2.INTER_LINEAR)
        # Nearest keeps angles valid: interpolating across the +-pi/2 wrap would invent angles.
        angle[rows, cols] = cv2.resize(net.angle, size, interpolation=cv2.INTER_NEAREST)
        width[rows, cols] = cv2.resize(net.width, size, interpolation=cv2.INTER_LINEAR) / crop.scale
    return GraspMaps(quality, angle, width)


def find_peaks(quality: np.ndarray, min_distance: int = 20, threshold: float = 0.2,
               max_peaks: int | None = None) -> list[tuple[int, int]]:
    """Local maxima (u, v) of ``quality``, best first, at least ``min_distance`` px apart (Chebyshev).

    A peak is a pixel equal to the maximum of its (2 min_distance + 1)^2
    neighbourhood with quality >= ``threshold`` and > 0; plateaus are thinned
    greedily, so two kept peaks are never closer than ``min_distance``.
    """
    size = 2 * int(min_distance) + 1
    dilated = cv2.dilate(quality, np.ones((size, size), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    is_peak = (quality >= dilated) & (quality >= threshold) & (quality > 0)
    vs, us = np.nonzero(is_peak)
    order = np.argsort(-quality[vs, us], kind="stable")
    kept: list[tuple[int, int]] = []
    for i in order:
        u, v = int(us[i]), int(vs[i])
        if all(max(abs(u - ku), abs(v - kv)) >= min_distance for ku, kv in kept):
            kept.append((u, v))
            if max_peaks is not None and len(kept) >= max_peaks:
                break
    return kept


def grasp_at(maps: GraspMaps, u: int, v: int, quality: float | None = None) -> Grasp2D:
    """The grasp the maps predict at camera pixel (u, v)."""
    q = float(maps.quality[v, u]) if quality is None else float(quality)
    return Grasp2D((float(u), float(v)), float(maps.angle[v, u]), float(maps.width[v, u]), min(max(q, 0.0), 1.0))


def grasps_from_maps(maps: GraspMaps, min_distance: int = 20, threshold: float = 0.2,
                     max_peaks: int | None = 5) -> list[Grasp2D]:
    """Ranked grasp candidates of the whole maps (the original ``detect_grasps``), best first."""
    return [grasp_at(maps, u, v) for u, v in find_peaks(maps.quality, min_distance, threshold, max_peaks)]

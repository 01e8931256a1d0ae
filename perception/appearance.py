"""Colour appearance of a masked object, to recognise the same object in a later frame.

A retried click must follow the object the user pointed at: when a failed grasp drops it, the clicked
pixel may now show the object it lay on. ``colour_signature(frame, mask)`` is the normalised
hue-saturation histogram of the object's pixels (brightness left out, as shading changes it when the
object turns or falls); ``same_colour(a, b)`` compares two signatures by their Bhattacharyya distance;
``colour_match(frame, signature)`` marks the pixels of the signature's colours, where to look for the object.
"""
from __future__ import annotations

import cv2
import numpy as np

from hardware.types import RGBDFrame
from perception.errors import PerceptionError, PerceptionReason

HUE_BINS = 30  # 6 degrees each: brown (25 deg) and orange (28 deg) share bins, so saturation must tell them apart
SATURATION_BINS = 8
MAX_DISTANCE = 0.5  # Bhattacharyya distance: one object seen twice stays well below, two colours well above
MIN_BIN_SHARE = 0.02  # of the object's pixels in a pixel's colour bin for that pixel to be of the object's colours


def colour_signature(frame: RGBDFrame, mask: np.ndarray) -> np.ndarray:
    """The normalised (HUE_BINS x SATURATION_BINS) hue-saturation histogram of ``frame.rgb`` inside ``mask``."""
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != frame.rgb.shape[:2]:
        raise PerceptionError(PerceptionReason.BAD_MASK, f"mask of shape {mask.shape} does not match the {frame.rgb.shape[:2]} image")
    if not mask.any():
        raise PerceptionError(PerceptionReason.BAD_MASK, "an empty mask has no colour")
    hsv = _hsv(frame)
    histogram = cv2.calcHist([hsv], [0, 1], mask.astype(np.uint8), [HUE_BINS, SATURATION_BINS], [0, 180, 0, 256])
    return histogram / histogram.sum()


def colour_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Bhattacharyya distance of two signatures: 0 for the same colours, 1 for colours that share no bin."""
    return float(cv2.compareHist(a.astype(np.float32), b.astype(np.float32), cv2.HISTCMP_BHATTACHARYYA))


def same_colour(a: np.ndarray, b: np.ndarray, max_distance: float = MAX_DISTANCE) -> bool:
    """Whether two signatures are of one object's colours (distance at most ``max_distance``)."""
    return colour_distance(a, b) <= max_distance


def colour_match(frame: RGBDFrame, signature: np.ndarray, min_share: float = MIN_BIN_SHARE) -> np.ndarray:
    """HxW bool: the pixels whose hue-saturation bin holds at least ``min_share`` of the signature's pixels."""
    hsv = _hsv(frame)
    hue_bin = hsv[..., 0].astype(np.int32) * HUE_BINS // 180
    saturation_bin = hsv[..., 1].astype(np.int32) * SATURATION_BINS // 256
    return signature[hue_bin, saturation_bin] >= min_share


def _hsv(frame: RGBDFrame) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(frame.rgb), cv2.COLOR_RGB2HSV)

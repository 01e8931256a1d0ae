"""The pixels of a mask, looked for in its bounding box only, and its holes.

``np.nonzero`` over a whole 640x480 camera image costs about 0.7 ms on the 2-core machine, and one
frame of the cycle asks for its target's pixels several times (grasp selection, the shape check, the
lift); ``cv2.boundingRect`` finds the box in a few hundredths of that. ``holes`` labels what a mask
encloses, for the segmenter's hole fill and container rule and the correction's specks.
"""
from __future__ import annotations

import cv2
import numpy as np


def bounding_box(mask: np.ndarray) -> tuple[int, int, int, int]:
    """(col, row, width, height) of the true pixels of an HxW mask; (0, 0, 0, 0) for an empty one."""
    return cv2.boundingRect(np.ascontiguousarray(mask, dtype=bool).view(np.uint8))


def mask_pixels(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the true pixels of an HxW mask, as ``np.nonzero(mask)`` gives them, in its order."""
    col, row, width, height = bounding_box(mask)
    rows, cols = np.nonzero(np.asarray(mask, dtype=bool)[row : row + height, col : col + width])
    return rows + row, cols + col


def holes(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The holes of an HxW mask, the 4-connected pieces of its complement that do not reach its edge, as
    (labels: HxW int, a hole's label on its pixels, 0 on the mask and on what reaches the edge; area: pixels
    per label, 0 for a label that is no hole)."""
    outside = np.pad(~np.asarray(mask, dtype=bool), 1, constant_values=True).astype(np.uint8)
    _, labels, stats, _ = cv2.connectedComponentsWithStats(outside, connectivity=4)
    edge = labels[0, 0]
    labels = labels[1:-1, 1:-1]
    area = stats[:, cv2.CC_STAT_AREA].copy()
    area[[0, edge]] = 0
    return np.where(labels == edge, 0, labels), area

"""The pixels of a mask, looked for in its bounding box only.

``np.nonzero`` over a whole 640x480 camera image costs about 0.7 ms on the 2-core machine, and one
frame of the cycle asks for its target's pixels several times (grasp selection, the shape check, the
lift); ``cv2.boundingRect`` finds the box in a few hundredths of that.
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

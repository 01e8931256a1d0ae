"""Per-cycle images: the camera image with the raw grasp (red), the corrected grasp (blue) and the mask outline
(drawn here for --save-images, or as an outline in the stage event for the console to draw)."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from perception.types import Grasp2D

RAW_COLOUR = (0, 0, 255)  # BGR red
CORRECTED_COLOUR = (255, 0, 0)  # BGR blue
MASK_COLOUR = (0, 255, 0)  # BGR green


def grasp_corners(grasp: Grasp2D) -> np.ndarray:
    """The grasp rectangle's corners (4, 2) px: ``width`` along the closing axis, half of it across (jaw size)."""
    u, v = grasp.center
    along = np.array([np.cos(grasp.angle), np.sin(grasp.angle)]) * grasp.width / 2.0
    across = np.array([-np.sin(grasp.angle), np.cos(grasp.angle)]) * grasp.width / 4.0
    centre = np.array([u, v])
    return np.array([centre - along - across, centre + along - across, centre + along + across, centre - along + across])


def mask_outline(mask: np.ndarray, tolerance_px: float = 1.5) -> list[list[int]]:
    """The largest region's outline as [[u, v], ...] camera pixels, simplified to within ``tolerance_px``
    (a few dozen points: small enough for every cycle's stage event)."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return []
    largest = max(contours, key=cv2.contourArea)
    return cv2.approxPolyDP(largest, tolerance_px, closed=True).reshape(-1, 2).tolist()


def draw_cycle(rgb: np.ndarray, mask: np.ndarray | None, raw: Grasp2D | None, corrected: Grasp2D | None) -> np.ndarray:
    """A BGR image ready for cv2.imwrite."""
    image = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR)
    if mask is not None and mask.any():
        contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(image, contours, -1, MASK_COLOUR, 2)
    for grasp, colour in ((raw, RAW_COLOUR), (corrected, CORRECTED_COLOUR)):
        if grasp is not None:
            corners = np.round(grasp_corners(grasp)).astype(np.int32)
            cv2.polylines(image, [corners], isClosed=True, color=colour, thickness=2)
            cv2.line(image, tuple(corners[0]), tuple(corners[3]), colour, 3)  # a jaw
            cv2.line(image, tuple(corners[1]), tuple(corners[2]), colour, 3)  # the other jaw
    return image


def save_cycle_image(directory: Path, instruction_id: int, rgb, mask, raw, corrected) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"cycle_{instruction_id:04d}.png"
    if not cv2.imwrite(str(path), draw_cycle(rgb, mask, raw, corrected)):
        raise OSError(f"{path}: could not write the cycle image")
    return path

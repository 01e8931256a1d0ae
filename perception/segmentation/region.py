"""The working-resolution mask that the stages pass on: one object's pixels over a window of the
working image that holds them (with room for the side walls taken back later), and the window's place.

A window, not a whole image, because the stages run per object, several times per prompt, and a
scene's objects are small: masks the size of the working image would make every step cost all of it.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass
class Region:
    """A working-resolution mask over the window whose top-left working pixel is (i0, j0)."""

    mask: np.ndarray
    i0: int
    j0: int

    @property
    def rows(self) -> slice:
        return slice(self.i0, self.i0 + self.mask.shape[0])

    @property
    def cols(self) -> slice:
        return slice(self.j0, self.j0 + self.mask.shape[1])

    def contains(self, pixel: tuple[int, int]) -> bool:
        i, j = pixel[0] - self.i0, pixel[1] - self.j0
        return 0 <= i < self.mask.shape[0] and 0 <= j < self.mask.shape[1] and bool(self.mask[i, j])

    def bbox(self) -> tuple[float, float, float, float]:
        """(u0, v0, u1, v1) in working pixels, pixel edges included."""
        j, i, w, h = cv2.boundingRect(self.mask.astype(np.uint8))
        return (float(self.j0 + j), float(self.i0 + i), float(self.j0 + j + w), float(self.i0 + i + h))

    def clipped(self, r0: int, r1: int, c0: int, c1: int) -> "Region | None":
        """The part inside rows r0..r1, columns c0..c1 (working px), or None when nothing is left."""
        keep = np.zeros_like(self.mask)
        keep[max(0, r0 - self.i0) : max(0, r1 - self.i0), max(0, c0 - self.j0) : max(0, c1 - self.j0)] = True
        mask = self.mask & keep
        return Region(mask, self.i0, self.j0) if np.any(mask) else None

"""The faults of a consumer stereo RGB-D camera (Intel RealSense D4xx class), applied to a rendered depth image.

A rendered depth buffer is perfect; a real one is not, and perception tuned on
perfect depth fails on the real sensor. ``StereoDepthModel.apply`` turns an
ideal depth image (metres, 0 = no reading) into what a D4xx-class sensor
reports, each fault as the reference facts describe it:

- noise whose RMS grows with the square of the distance,
  z^2 * subpixel / (f_px * baseline);
- quantisation to the 16UC1 image's 1 mm steps;
- an invalid band (zeros) beside the left edge of foreground objects, where
  one camera of the stereo pair cannot see the background: about
  f_px * baseline * (1 / z_fg - 1 / z_bg) pixels wide;
- holes on dark surfaces (too little texture for the IR pattern);
- flying pixels along depth edges, between foreground and background.

Everything is seeded; the model needs the colour image (dark surfaces) and
the focal length in pixels.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EDGE_JUMP_M = 0.02  # a depth step larger than this between neighbours is an object edge


@dataclass(frozen=True)
class StereoDepthModel:
    baseline_m: float = 0.050
    subpixel: float = 0.08
    quantum_m: float = 0.001
    dark_luminance: float = 35.0  # 0..255; darker pixels lose their reading with dark_hole_probability
    dark_hole_probability: float = 0.7
    flying_pixel_probability: float = 0.3  # of the pixels just beside a depth edge

    def apply(self, depth: np.ndarray, rgb: np.ndarray, f_px: float, rng: np.random.Generator) -> np.ndarray:
        """The sensor's depth image (float32 metres, 0 = no reading) for the ideal ``depth``."""
        z = depth.astype(np.float64)
        valid = z > 0.0
        sigma = z ** 2 * self.subpixel / (f_px * self.baseline_m)
        noisy = z + rng.standard_normal(z.shape) * sigma
        noisy = self._flying_pixels(noisy, z, valid, rng)
        noisy = np.round(noisy / self.quantum_m) * self.quantum_m
        holes = ~valid | self._left_shadow(z, valid, f_px) | self._dark(rgb, rng)
        noisy[holes] = 0.0
        return noisy.astype(np.float32)

    def _left_shadow(self, z: np.ndarray, valid: np.ndarray, f_px: float) -> np.ndarray:
        """Zeros left of each foreground edge (the background the left camera cannot see beside it)."""
        height, width = z.shape
        # an edge where the pixel to the right is nearer (a foreground object starts)
        rows, cols = np.nonzero(valid[:, :-1] & valid[:, 1:] & (z[:, :-1] - z[:, 1:] > EDGE_JUMP_M))
        z_bg, z_fg = z[rows, cols], z[rows, cols + 1]
        band = np.round(f_px * self.baseline_m * (1.0 / z_fg - 1.0 / z_bg)).astype(np.int64)
        # Each edge's band [col + 1 - band, col + 1) as +1 / -1 steps whose running sum marks it: one pass
        # over the image instead of a loop per row and edge.
        steps = np.zeros((height, width + 1), np.int32)
        np.add.at(steps, (rows, np.maximum(0, cols + 1 - band)), 1)
        np.add.at(steps, (rows, cols + 1), -1)
        return np.cumsum(steps, axis=1)[:, :width] > 0

    def _dark(self, rgb: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        luminance = rgb[..., :3].astype(np.float64) @ np.array([0.299, 0.587, 0.114])
        return (luminance < self.dark_luminance) & (rng.random(luminance.shape) < self.dark_hole_probability)

    def _flying_pixels(self, noisy: np.ndarray, z: np.ndarray, valid: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Pixels on a depth edge read a depth between the two sides."""
        out = noisy.copy()
        for axis in (0, 1):
            near = np.roll(z, -1, axis=axis)
            both = valid & np.roll(valid, -1, axis=axis)
            edge = both & (np.abs(z - near) > EDGE_JUMP_M)
            if axis == 0:
                edge[-1, :] = False
            else:
                edge[:, -1] = False
            fly = edge & (rng.random(z.shape) < self.flying_pixel_probability)
            mix = rng.random(z.shape)
            out[fly] = (mix * z + (1.0 - mix) * near)[fly]
        return out

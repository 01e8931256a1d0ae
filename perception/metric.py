"""The rectangle metric of the Cornell / Jacquard grasp benchmarks (as the GR-ConvNet and GG-CNN code implements it).

A predicted grasp is correct when, against at least one ground-truth
rectangle of its image, the angle difference modulo pi is at most 30 degrees
and the IoU of the two rectangles is strictly greater than 0.25. IoU is
counted on the rasterised polygons: a pixel belongs to a rectangle when its
centre lies inside it (pixel (u, v) has its centre at (u, v)).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np

from perception.postprocess import wrap_angle
from perception.types import Grasp2D

ANGLE_THRESHOLD = math.radians(30.0)
IOU_THRESHOLD = 0.25
# Pixel centres exactly on an edge: nudging them by less than any real coordinate
# difference makes rasterisation half-open, so integer rectangles cover exactly their area.
_TIE_BREAK = np.array([1e-7, 1.3e-7])


@dataclass(frozen=True)
class GraspRectangle:
    """A grasp rectangle in image pixels: ``points`` is 4x2 (u, v); edge 0->1 runs along the grasp
    axis (the opening, as in the Cornell files) and edge 1->2 across it (the jaw size)."""

    points: np.ndarray

    @classmethod
    def from_center(cls, center: tuple[float, float], angle: float, length: float, jaw: float) -> "GraspRectangle":
        """Rectangle of ``length`` px along the grasp axis at ``angle`` (from +u towards +v) and ``jaw`` px across."""
        axis = np.array([math.cos(angle), math.sin(angle)]) * length / 2
        across = np.array([-math.sin(angle), math.cos(angle)]) * jaw / 2
        c = np.asarray(center, dtype=np.float64)
        return cls(np.array([c - axis - across, c + axis - across, c + axis + across, c - axis + across]))

    @classmethod
    def from_grasp(cls, grasp: Grasp2D, jaw: float | None = None) -> "GraspRectangle":
        """The rectangle of a predicted grasp; jaw size defaults to width / 2 (the GR-ConvNet convention)."""
        return cls.from_center(grasp.center, grasp.angle, grasp.width, grasp.width / 2 if jaw is None else jaw)

    @property
    def center(self) -> tuple[float, float]:
        c = self.points.mean(axis=0)
        return float(c[0]), float(c[1])

    @property
    def angle(self) -> float:
        """Direction of the grasp axis (edge 0->1), from +u towards +v, in (-pi/2, pi/2]."""
        d = self.points[1] - self.points[0]
        return wrap_angle(math.atan2(d[1], d[0]))

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.points[1] - self.points[0]))

    @property
    def jaw(self) -> float:
        return float(np.linalg.norm(self.points[2] - self.points[1]))

    def rasterise(self, origin: tuple[int, int], shape: tuple[int, int]) -> np.ndarray:
        """Bool mask (rows, cols) = ``shape`` whose pixel (0, 0) is image pixel ``origin`` (u, v)."""
        vs, us = np.mgrid[origin[1]:origin[1] + shape[0], origin[0]:origin[0] + shape[1]]
        px = us + _TIE_BREAK[0]
        py = vs + _TIE_BREAK[1]
        p = self.points
        signed_area = np.sum(p[:, 0] * np.roll(p[:, 1], -1) - np.roll(p[:, 0], -1) * p[:, 1])
        orientation = 1.0 if signed_area >= 0 else -1.0
        inside = np.ones(shape, dtype=bool)
        for i in range(4):
            a, b = p[i], p[(i + 1) % 4]
            cross = (b[0] - a[0]) * (py - a[1]) - (b[1] - a[1]) * (px - a[0])
            inside &= orientation * cross > 0
        return inside

    def iou(self, other: "GraspRectangle") -> float:
        """Intersection over union of the two rasterised rectangles."""
        both = np.vstack([self.points, other.points])
        u0, v0 = np.floor(both.min(axis=0)).astype(int) - 1
        u1, v1 = np.ceil(both.max(axis=0)).astype(int) + 1
        shape = (v1 - v0 + 1, u1 - u0 + 1)
        a, b = self.rasterise((u0, v0), shape), other.rasterise((u0, v0), shape)
        union = int(np.count_nonzero(a | b))
        return 0.0 if union == 0 else int(np.count_nonzero(a & b)) / union


def angle_difference(a: float, b: float) -> float:
    """|a - b| modulo pi, in [0, pi/2] (a grasp and its half turn are the same grasp)."""
    return abs((a - b + math.pi / 2) % math.pi - math.pi / 2)


def _as_rectangle(grasp: Grasp2D | GraspRectangle) -> GraspRectangle:
    return grasp if isinstance(grasp, GraspRectangle) else GraspRectangle.from_grasp(grasp)


def max_iou(predicted: Grasp2D | GraspRectangle, ground_truth: Iterable[GraspRectangle],
            angle_threshold: float = ANGLE_THRESHOLD) -> float:
    """Largest IoU with a ground-truth rectangle whose angle is within ``angle_threshold`` (0 if none)."""
    rect = _as_rectangle(predicted)
    best = 0.0
    for gt in ground_truth:
        if angle_difference(rect.angle, gt.angle) <= angle_threshold:
            best = max(best, rect.iou(gt))
    return best


def is_grasp_correct(predicted: Grasp2D | GraspRectangle, ground_truth: Iterable[GraspRectangle],
                     angle_threshold: float = ANGLE_THRESHOLD, iou_threshold: float = IOU_THRESHOLD) -> bool:
    """The rectangle metric: angle within 30 degrees (mod pi) and IoU > 0.25 against any ground truth."""
    return max_iou(predicted, ground_truth, angle_threshold) > iou_threshold


def rectangles_from_array(rows: np.ndarray) -> list[GraspRectangle]:
    """Rectangles from an (N, 5) array of (u, v, angle, opening, jaw) rows (pixels, rad)."""
    rows = np.asarray(rows, dtype=np.float64).reshape(-1, 5)
    return [GraspRectangle.from_center((u, v), angle, opening, jaw) for u, v, angle, opening, jaw in rows]


def grasp_matches(predicted: Grasp2D | GraspRectangle, ground_truth, angle_threshold: float = ANGLE_THRESHOLD,
                  iou_threshold: float = IOU_THRESHOLD) -> bool:
    """is_grasp_correct for ground truth given as GraspRectangles or an (N, 5) (u, v, angle, opening, jaw) array."""
    if isinstance(ground_truth, np.ndarray):
        ground_truth = rectangles_from_array(ground_truth)
    return is_grasp_correct(predicted, ground_truth, angle_threshold, iou_threshold)

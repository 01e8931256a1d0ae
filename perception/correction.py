"""Geometry-based grasp correction: the seed paper's Algorithm 1 on the target mask.

Given a predicted grasp (centre, angle, width px) and the target's mask:

1. crop the mask by the grasp rectangle (below);
2. centre := centroid of the cropped mask (image moments m10/m00, m01/m00);
3. angle := the axis of the crop's minimum-area rectangle nearest the
   predicted angle, unless it differs from the prediction by more than
   ``angle_threshold_deg`` (then the predicted angle stays);
4. width := distance between the two points where the grasp axis (through the
   new centre, at the new angle) crosses the convex hull of the crop's
   contour, plus the margin ``margin_px``, bounded by ``max_width_px``.

The crop is the grasp rectangle centred on the predicted centre at the
predicted angle, sized so that the geometry can actually correct it:

- across the grasp axis it spans ``jaw_ratio`` x predicted width (default 1.0,
  at least ``min_jaw_px``). With GR-ConvNet's jaw convention (0.5) the crop is
  usually narrower than the object is wide; the cropped piece is then a
  parallelogram whose minimum-area rectangle follows the crop's own cut edges
  (area J(W/cos d + J tan d) < W(J/cos d + W tan d) when J < W), so step 3
  would hand back the predicted angle and never correct it;
- along the axis it spans ``max(max_width_px, predicted width)``: a rectangle
  only as long as the predicted opening would cut the object wherever the
  network under-estimated the width, and step 4 could never widen a
  too-narrow grasp; what lies beyond the gripper's reach cannot be grasped.

Why 30 degrees: the two axes of a rectangle are 90 degrees apart, so the
nearest one is always within 45 degrees of the prediction; near 45 degrees the
crop is close to square and which side is "long" flips with a few pixels of
mask noise. 30 degrees keeps every correction inside the tolerance of the
rectangle metric (so a prediction the metric accepts by angle is never turned
into a different grasp) and rejects the unstable 30-45 degree band.

When the centroid of step 2 falls into a hole of the mask (a tape's inside, between the arms of a
C; a speck of a few pixels is no hole, ``max_speck_px``), a grasp there would span the whole object: the raw grasp is returned (reason
"centroid_in_hole"). Grasping the ring's wall instead scores better on the rectangle metric but
holds worse in the simulation (the fingers tip the wall up); docs/results.md has the figures.
A centroid on a container's inside (a floor, ``TargetMask.inside``) says nothing about where to hold
its walls. A round container (a mug, a bowl) keeps the raw grasp, usually on a wall (reason
"centroid_in_container"): a grasp centred on its floor spans it, its curved walls slip out, and the
lift refuses it anyway (the fingers would land on the rim). An open box or a tray, whose outline fills
its minimum-area rectangle (``box_fill``, the lift's own whole-box test), is grasped across its narrow
side through its middle, the side plus the margin (reason "across_box"), as the lift would grasp it
outside its walls; a box wider than ``max_width_px`` keeps the raw grasp.

Degenerate cases (empty crop, a sliver, an axis that misses the hull, a bad
mask) return the raw grasp with ``corrected=False`` and a reason; the
function never raises.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from perception.errors import PerceptionReason
from perception.lift import LiftParams, across_narrow_side, box_outline
from perception.metric import angle_difference
from perception.pixels import holes
from perception.postprocess import wrap_angle
from perception.types import Grasp2D, TargetMask

# Boundary pixel centres lie on average half a pixel inside the object's edge, on each side.
PIXEL_EXTENT_PX = 1.0


@dataclass(frozen=True)
class CorrectionParams:
    """Parameters of Algorithm 1 (pixels of the image the grasp and mask live in).

    angle_threshold_deg: largest accepted change of angle (see module docstring).
    margin_px: delta added to the hull width; the paper uses 25 px for Cornell
        and 5 px for Jacquard annotations (25 px is about 3 cm in the workcell camera).
    max_width_px: upper bound of the corrected width and the crop's length along
        the grasp axis: the gripper's maximum opening in pixels at the object
        (see perception.lift.pixels_for_distance).
    jaw_ratio, min_jaw_px: crop extent across the grasp axis = max(jaw_ratio * width, min_jaw_px).
    min_area_px: crops with fewer mask pixels are slivers, not objects.
    max_speck_px: holes of the mask smaller than this are specks of missing depth, not a ring's hole.
    box_fill: share of its minimum-area rectangle a container's outline fills to be an open box, not a
        round container (see the module docstring); the lift's own test.
    """

    angle_threshold_deg: float = 30.0
    margin_px: float = 25.0
    max_width_px: float = 150.0
    jaw_ratio: float = 1.0
    min_jaw_px: float = 10.0
    min_area_px: int = 20
    max_speck_px: int = 20
    box_fill: float = LiftParams.box_fill


@dataclass(frozen=True)
class CorrectionResult:
    """The grasp to use, whether Algorithm 1 changed it, and why.

    reason: ``corrected`` (centre, angle and width from the mask), ``angle_kept`` (centre and width
    corrected, the rectangle's angle was beyond the threshold), ``across_box`` (an open box's grasp), or
    why the raw grasp is returned (``empty_crop``, ``sliver``, ``centroid_in_hole``,
    ``centroid_in_container``, ``axis_misses_hull``, ``bad_mask``, ``bad_grasp``); see PerceptionReason.
    """

    grasp: Grasp2D
    corrected: bool
    reason: PerceptionReason
    raw: Grasp2D
    width_clipped: bool = False
    crop_touches_border: bool = False


def _crop_polygon(grasp: Grasp2D, params: CorrectionParams) -> np.ndarray:
    length = max(params.max_width_px, grasp.width)
    jaw = max(params.jaw_ratio * grasp.width, params.min_jaw_px)
    axis = np.array([math.cos(grasp.angle), math.sin(grasp.angle)])
    normal = np.array([-axis[1], axis[0]])
    c = np.asarray(grasp.center, dtype=np.float64)
    half_l, half_j = axis * length / 2, normal * jaw / 2
    return np.array([c - half_l - half_j, c + half_l - half_j, c + half_l + half_j, c - half_l + half_j])


def _chord(hull: np.ndarray, point: np.ndarray, direction: np.ndarray) -> tuple[float, float] | None:
    """Parameters (t_min, t_max) where point + t * direction crosses the convex polygon ``hull``."""
    ts = []
    n = len(hull)
    for i in range(n):
        a, b = hull[i], hull[(i + 1) % n]
        edge = b - a
        denom = direction[0] * edge[1] - direction[1] * edge[0]
        if abs(denom) < 1e-12:
            continue
        diff = a - point
        t = (diff[0] * edge[1] - diff[1] * edge[0]) / denom
        s = (diff[0] * direction[1] - diff[1] * direction[0]) / denom
        if -1e-9 <= s <= 1 + 1e-9:
            ts.append(t)
    if len(ts) < 2 or min(ts) > 0 or max(ts) < 0:
        return None
    return min(ts), max(ts)


def _specks_filled(window: np.ndarray, max_area: int) -> np.ndarray:
    """The mask ``window`` with its holes of fewer than ``max_area`` pixels filled: pixels a depth drop-out or
    the segmenter's trim took out of an object, not a ring's hole. A hole the window's edge cuts is kept."""
    labels, area = holes(window)
    return np.asarray(window, dtype=bool) | ((area > 0) & (area < max_area))[labels]


def _container(grasp: Grasp2D, mask: np.ndarray, params: CorrectionParams) -> CorrectionResult:
    """The grasp of a container whose inside holds the crop's centroid: across an open box's narrow side through
    its middle, or the raw grasp of a round container or of a box wider than ``max_width_px``."""
    corners = box_outline(mask, params.box_fill)
    if corners is not None:
        across = across_narrow_side(corners, PIXEL_EXTENT_PX + params.margin_px, grasp.quality)
        if across.width <= params.max_width_px:
            return CorrectionResult(across, True, PerceptionReason.ACROSS_BOX, grasp)
    return CorrectionResult(grasp, False, PerceptionReason.CENTROID_IN_CONTAINER, grasp)


def correct_grasp(grasp: Grasp2D, mask: TargetMask | np.ndarray,
                  params: CorrectionParams = CorrectionParams()) -> CorrectionResult:
    """Algorithm 1: the grasp re-centred, re-aligned and re-sized on the target mask (never raises)."""

    def raw(reason: PerceptionReason) -> CorrectionResult:
        return CorrectionResult(grasp, False, reason, grasp)

    values = (*grasp.center, grasp.angle, grasp.width)
    if not all(math.isfinite(float(x)) for x in values) or grasp.width < 0:
        return raw(PerceptionReason.BAD_GRASP)
    m = np.asarray(mask.mask if isinstance(mask, TargetMask) else mask)
    if m.ndim != 2 or m.size == 0:
        return raw(PerceptionReason.BAD_MASK)

    polygon = _crop_polygon(grasp, params)
    h, w = m.shape
    u0, v0 = (max(0, int(math.floor(x)) - 1) for x in polygon.min(axis=0))
    u1, v1 = min(w, int(math.ceil(polygon[:, 0].max())) + 2), min(h, int(math.ceil(polygon[:, 1].max())) + 2)
    if u0 >= u1 or v0 >= v1:
        return raw(PerceptionReason.EMPTY_CROP)
    region = np.zeros((v1 - v0, u1 - u0), dtype=np.uint8)
    shift = 4  # sub-pixel corners for fillConvexPoly
    corners = np.round((polygon - [u0, v0]) * (1 << shift)).astype(np.int32)
    cv2.fillConvexPoly(region, corners, 1, lineType=cv2.LINE_8, shift=shift)
    crop = (region.astype(bool) & _specks_filled(m[v0:v1, u0:u1], params.max_speck_px)).astype(np.uint8)
    area = int(crop.sum())
    if area == 0:
        return raw(PerceptionReason.EMPTY_CROP)
    if area < params.min_area_px:
        return raw(PerceptionReason.SLIVER)

    moments = cv2.moments(crop, binaryImage=True)
    centre = np.array([moments["m10"] / moments["m00"], moments["m01"] / moments["m00"]])
    ci, cj = int(round(centre[1])), int(round(centre[0]))
    ci, cj = min(max(ci, 0), crop.shape[0] - 1), min(max(cj, 0), crop.shape[1] - 1)
    if not crop[ci, cj]:
        return raw(PerceptionReason.CENTROID_IN_HOLE)
    inside = mask.inside if isinstance(mask, TargetMask) else None
    if inside is not None and _specks_filled(inside[v0:v1, u0:u1], params.max_speck_px)[ci, cj]:
        return _container(grasp, m, params)

    contours, _ = cv2.findContours(crop, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    points = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(np.float32)
    hull = cv2.convexHull(points).reshape(-1, 2).astype(np.float64)
    box = cv2.minAreaRect(hull.astype(np.float32))
    if len(hull) < 3 or min(box[1]) < 1.0:
        return raw(PerceptionReason.SLIVER)
    corners_box = cv2.boxPoints(box)
    side = corners_box[1] - corners_box[0]
    first_axis = math.atan2(float(side[1]), float(side[0]))
    candidates = [wrap_angle(first_axis), wrap_angle(first_axis + math.pi / 2)]
    rect_angle = min(candidates, key=lambda a: angle_difference(a, grasp.angle))
    angle_kept = math.degrees(angle_difference(rect_angle, grasp.angle)) > params.angle_threshold_deg
    angle = wrap_angle(grasp.angle) if angle_kept else rect_angle

    direction = np.array([math.cos(angle), math.sin(angle)])
    chord = _chord(hull, centre, direction)
    if chord is None or chord[1] - chord[0] <= 0:
        return raw(PerceptionReason.AXIS_MISSES_HULL)
    width = chord[1] - chord[0] + PIXEL_EXTENT_PX + params.margin_px
    width_clipped = bool(width > params.max_width_px)
    width = min(width, params.max_width_px)

    inner = cv2.erode(region, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    touches = bool((crop & (1 - inner)).any())
    corrected = Grasp2D((float(centre[0] + u0), float(centre[1] + v0)), float(angle), float(width), grasp.quality)
    return CorrectionResult(corrected, True, PerceptionReason.ANGLE_KEPT if angle_kept else PerceptionReason.CORRECTED, grasp,
                            width_clipped=width_clipped, crop_touches_border=touches)


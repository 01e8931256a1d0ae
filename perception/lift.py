"""Image grasp -> top-down ``GraspPose`` in the robot base frame (depth, intrinsics, camera pose).

- Depth at the grasp centre: median of the valid readings in a small window
  (inside the mask when one is given), grown when the window holds only
  holes, so single missing or noisy pixels do not move the grasp.
- Position: the centre back-projected at that depth (the object's top at the
  grasp) and lowered by the grasp depth: ``depth_fraction`` (0.5) of the
  object's height, at most ``max_grasp_depth`` (fingers are short) and never
  closer than ``min_clearance`` to the surface under the fingers. That
  surface is the highest one either finger sweeps over as it descends at the
  opening and closes onto the object (a strip along the grasp axis, one finger
  wide, outside the mask): for an object lying on another one it is the lower
  object's top, not the table, so the fingers do not jam into it. Without
  enough valid pixels there it is the median height of a ring just outside the
  mask, or the table plane z = 0 of the base frame when there is no mask.
  When that surface is less than ``min_finger_depth`` below the object's top
  (a finger would land on a taller neighbour; the table beside an object
  thinner than that, a plate, is no neighbour), the opening is narrowed in
  ``narrowing_step`` steps, down to the object's extent along the axis plus
  ``finger_clearance`` on each side, until the neighbour is out of the sweep;
  when none clears it, the grasp turns about its centre, the least turn
  first, in ``turn_step`` steps (15 degrees) up to a quarter turn, to the
  first axis along which some opening clears both fingers (a small object
  among taller ones is often free on another side); when none does, the
  grasp is refused with reason ``fingers_blocked``, so the tree tries
  another grasp. The pose's ``image_grasp`` is then the turned grasp.
- The whole-box grasp, for an open box or tray and for a plate: when the
  mask's outline fills its minimum-area rectangle (``box_fill``; a disc
  fills pi/4), its narrow side fits the opening, and the object is either
  lower than ``plate_height`` or an open box grasped on its floor (the mask
  along the grasp axis, as far as the fingers open, rises more than
  ``min_finger_depth`` above the centre on both sides), the grasp becomes
  the one across the narrow side, through the middle, opening to that side
  plus ``finger_clearance`` a side, with the walls' or the plate's top
  (``rim_percentile`` of the mask's heights) as the object's top, so the
  fingers reach down outside the walls. A grasp across one 4 mm wall, one
  corner or one end of a plate slips. When a neighbour blocks the
  whole-box grasp, the grasp as given is lifted instead. Round containers
  (a mug, a bowl) keep their grasp: their curved walls slip out of a
  whole-object grasp (docs/results.md).
- Orientation: z axis = approach, straight down (base -z); x axis = closing
  direction = the image grasp axis back-projected at the object's depth and
  projected onto the table, with its yaw wrapped to (-pi/2, pi/2] (a parallel
  gripper is symmetric under a half turn, and this keeps the wrist's turn small).
- Opening: the grasp width in pixels as a distance in metres at that depth,
  clipped to ``max_opening``.
- Target centre: the mask's centroid back-projected at that depth (for placing
  the object by its centre).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import cv2
import numpy as np

from hardware.types import RGBDFrame
from perception.errors import PerceptionError, PerceptionReason
from perception.pixels import mask_pixels
from perception.types import Grasp2D, GraspPose, TargetMask

SUPPORT_NOISE = 0.003  # m: depth noise of the support estimate near the table (add it to a clearance)


@dataclass(frozen=True)
class LiftParams:
    """Grasp depth and depth-sampling parameters (metres, pixels)."""

    depth_fraction: float = 0.5
    max_grasp_depth: float = 0.04
    min_clearance: float = 0.005
    window_px: int = 3  # half-size of the first depth window (7x7 px)
    max_window_px: int = 15
    ring_inner_px: int = 4
    ring_outer_px: int = 14
    min_ring_pixels: int = 20
    finger_width: float = 0.02  # m across the grasp axis (Jaco2 finger)
    finger_thickness: float = 0.012  # m along the axis, beyond the opening
    finger_percentile: float = 80.0  # of the heights under one finger: its highest surface, robust to depth noise
    min_finger_pixels: int = 15
    min_finger_depth: float = 0.01  # m below the object's top the fingers must reach to grip it
    finger_clearance: float = 0.008  # m left between a finger and the object when the opening is narrowed
    narrowing_step: float = 0.005  # m the opening shrinks per try when a finger would land on a neighbour
    turn_step: float = math.pi / 12  # rad a blocked grasp turns per try about its centre, up to a quarter turn
    box_fill: float = 0.9  # of its min-area rectangle an outline must fill to be a box (a disc fills pi/4)
    plate_height: float = 0.02  # m: lower than this, an object is gripped by its top few mm (a plate)
    rim_percentile: float = 95.0  # of the mask's heights: an open box's wall tops, robust to depth noise


def _mask_of(mask: TargetMask | np.ndarray | None, shape) -> np.ndarray | None:
    if mask is None:
        return None
    m = np.asarray(mask.mask if isinstance(mask, TargetMask) else mask).astype(bool, copy=False)
    if m.shape != tuple(shape):
        raise PerceptionError(PerceptionReason.BAD_MASK, f"target mask is {m.shape}, the frame is {tuple(shape)}: segment this frame")
    return m


def centre_depth(frame: RGBDFrame, center: tuple[float, float], mask: np.ndarray | None = None,
                 params: LiftParams = LiftParams()) -> float:
    """Robust camera depth (m) at ``center``: median of valid readings in a growing window.

    Raises PerceptionError(PerceptionReason.NO_DEPTH) when the largest window holds no valid reading.
    """
    h, w = frame.depth.shape
    u, v = int(round(center[0])), int(round(center[1]))
    if not (0 <= u < w and 0 <= v < h):
        raise PerceptionError(PerceptionReason.BAD_GRASP, f"grasp centre ({center[0]:.1f}, {center[1]:.1f}) is outside the {w}x{h} image")
    r = params.window_px
    while True:
        rows, cols = slice(max(0, v - r), v + r + 1), slice(max(0, u - r), u + r + 1)
        d = frame.depth[rows, cols]
        valid = np.isfinite(d) & (d > 0)
        if mask is not None and (valid & mask[rows, cols]).any():
            valid &= mask[rows, cols]
        if valid.any():
            return float(np.median(d[valid]))
        if r >= params.max_window_px:
            raise PerceptionError(PerceptionReason.NO_DEPTH, f"no valid depth within {r} px of grasp centre ({u}, {v}): "
                                              "re-perceive or check the depth camera")
        r = min(2 * r + 1, params.max_window_px)


def back_project(frame: RGBDFrame, u, v, depth) -> np.ndarray:
    """Points in the base frame (..., 3) of pixels (u, v) at camera depth ``depth`` (m)."""
    K = frame.K
    z = np.asarray(depth, dtype=np.float64)
    x = (np.asarray(u, dtype=np.float64) - K[0, 2]) / K[0, 0] * z
    y = (np.asarray(v, dtype=np.float64) - K[1, 2]) / K[1, 1] * z
    camera = np.stack(np.broadcast_arrays(x, y, z), axis=-1)
    return camera @ frame.T_base_camera[:3, :3].T + frame.T_base_camera[:3, 3]


def heights_above_table(depth: np.ndarray, K: np.ndarray, T_base_camera: np.ndarray) -> np.ndarray:
    """Height (m above the table, base z) of the surface seen at every pixel; NaN where depth is missing.

    Single-pixel noise is removed with a 3x3 median so that neither the grasp labels' geometry nor the
    detector's height channel (``perception.detector.height_image``) follows sensor speckle.
    """
    d = np.asarray(depth, dtype=np.float32).copy()
    valid = np.isfinite(d) & (d > 0)
    d[~valid] = 0.0
    d = cv2.medianBlur(d, 3)
    h, w = d.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    x = (u - K[0, 2]) / K[0, 0] * d
    y = (v - K[1, 2]) / K[1, 1] * d
    R, t = T_base_camera[:3, :3], T_base_camera[:3, 3]
    z = R[2, 0] * x + R[2, 1] * y + R[2, 2] * d + t[2]
    z[d <= 0] = np.nan
    return z.astype(np.float32)


def pixel_ray_depth_at_height(u: float, v: float, height: float, K: np.ndarray, T_base_camera: np.ndarray) -> float:
    """Camera depth (m along the optical axis) where the ray through pixel (u, v) meets the plane z = height."""
    ray_cam = np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])
    ray_base = T_base_camera[:3, :3] @ ray_cam
    if abs(ray_base[2]) < 1e-9:
        raise PerceptionError(PerceptionReason.BAD_CAMERA, "the camera does not look down at the table")
    return float((height - T_base_camera[2, 3]) / ray_base[2])


def _pixels_per_metre(frame: RGBDFrame, z_cam: float) -> float:
    return 0.5 * (frame.K[0, 0] + frame.K[1, 1]) / z_cam


def pixels_for_distance(frame: RGBDFrame, center: tuple[float, float], distance: float,
                        mask: TargetMask | np.ndarray | None = None) -> float:
    """How many pixels ``distance`` metres span at the depth of ``center`` (e.g. the gripper's
    maximum opening, for CorrectionParams.max_width_px)."""
    z = centre_depth(frame, center, _mask_of(mask, frame.depth.shape))
    return float(distance * _pixels_per_metre(frame, z))


def _support_height(frame: RGBDFrame, mask: np.ndarray | None, params: LiftParams) -> float:
    """Base-frame z of the surface around the object (ring outside the mask), or the table plane 0."""
    if mask is None:
        return 0.0
    vs, us = mask_pixels(mask)
    if len(vs) == 0:
        return 0.0
    h, w = mask.shape
    pad = params.ring_outer_px + 1
    v0, v1 = max(0, vs.min() - pad), min(h, vs.max() + pad + 1)
    u0, u1 = max(0, us.min() - pad), min(w, us.max() + pad + 1)
    m = mask[v0:v1, u0:u1].astype(np.uint8)
    outer = cv2.dilate(m, np.ones((2 * params.ring_outer_px + 1,) * 2, np.uint8))
    inner = cv2.dilate(m, np.ones((2 * params.ring_inner_px + 1,) * 2, np.uint8))
    d = frame.depth[v0:v1, u0:u1]
    ring = (outer > 0) & (inner == 0) & np.isfinite(d) & (d > 0)
    if ring.sum() < params.min_ring_pixels:
        return 0.0
    rv, ru = np.nonzero(ring)
    points = back_project(frame, ru + u0, rv + v0, d[rv, ru])
    return float(np.median(points[:, 2]))


def _thin_on_support(frame: RGBDFrame, mask: np.ndarray, floor: float, params: LiftParams) -> bool:
    """Whether the object stands less than ``min_finger_depth`` (and the depth noise) above the surface around
    it, and the fingers' floor is that surface: a plate on the table, which the fingers may only grip at
    ``min_clearance`` above it, not a neighbour. Taller objects (a cup whose grasp centre is its inner floor
    included) keep the refusal."""
    support = _support_height(frame, mask, params)
    if floor > support + SUPPORT_NOISE:
        return False
    top = _top_height(frame, mask)
    # Without depth on the object nothing says it stands taller than a plate.
    return top is None or top - support < params.min_finger_depth + SUPPORT_NOISE


def _top_height(frame: RGBDFrame, mask: np.ndarray) -> float | None:
    """Base-frame z (m) of the object's top, the 95th percentile of its mask's heights; None without depth."""
    vs, us = mask_pixels(mask)
    d = frame.depth[vs, us]
    seen = np.isfinite(d) & (d > 0)
    if not seen.any():
        return None
    return float(np.percentile(back_project(frame, us[seen], vs[seen], d[seen])[:, 2], 95))


def _finger_floor(frame: RGBDFrame, mask: np.ndarray, center, angle: float, opening_px: float,
                  z_cam: float, params: LiftParams) -> float | None:
    """Base-frame z of the highest surface under either finger's sweep, or None with too few valid pixels.

    Each finger's strip runs along the grasp axis from the centre to the
    opening plus the finger's thickness, one finger wide, with the (slightly
    grown) mask left out: the object itself is what the fingers close on.
    """
    px_per_m = _pixels_per_metre(frame, z_cam)
    reach = opening_px / 2 + params.finger_thickness * px_per_m
    half_width = params.finger_width * px_per_m / 2
    h, w = frame.depth.shape
    axis = np.array([math.cos(angle), math.sin(angle)])
    normal = np.array([-axis[1], axis[0]])
    c = np.asarray(center, dtype=np.float64)
    strips = []
    for sign in (-1.0, 1.0):
        tip = c + sign * axis * reach
        strips.append(np.array([c - normal * half_width, tip - normal * half_width,
                                tip + normal * half_width, c + normal * half_width]))
    # Work in the strips' bounding window (the dilation needs 2 px more around it), not the whole image.
    corners = np.concatenate(strips)
    u0, v0 = (max(0, int(math.floor(x)) - 3) for x in corners.min(axis=0))
    u1, v1 = min(w, int(math.ceil(corners[:, 0].max())) + 4), min(h, int(math.ceil(corners[:, 1].max())) + 4)
    if u0 >= u1 or v0 >= v1:
        return None
    gu0, gv0 = max(0, u0 - 2), max(0, v0 - 2)
    grown = cv2.dilate(mask[gv0:min(h, v1 + 2), gu0:min(w, u1 + 2)].astype(np.uint8), np.ones((5, 5), np.uint8))
    outside = grown[v0 - gv0:v1 - gv0, u0 - gu0:u1 - gu0] == 0
    d = frame.depth[v0:v1, u0:u1]
    valid = np.isfinite(d) & (d > 0) & outside
    floors = []
    for strip in strips:
        region = np.zeros(d.shape, np.uint8)
        cv2.fillConvexPoly(region, np.round((strip - [u0, v0]) * 16).astype(np.int32), 1, lineType=cv2.LINE_8, shift=4)
        under = (region > 0) & valid
        if under.sum() < params.min_finger_pixels:
            continue
        rv, ru = np.nonzero(under)
        z = back_project(frame, ru + u0, rv + v0, d[rv, ru])[:, 2]
        floors.append(float(np.percentile(z, params.finger_percentile)))
    return max(floors) if floors else None


def box_outline(mask: np.ndarray, fill: float) -> np.ndarray | None:
    """The corners (4, 2) px of the mask's minimum-area rectangle when its largest outline fills at least
    ``fill`` of it (a box seen from above), else None."""
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    if not contours:
        return None
    outline = max(contours, key=cv2.contourArea)
    rect = cv2.minAreaRect(outline)
    w, h = rect[1]
    if w * h <= 0 or cv2.contourArea(outline) < fill * w * h:
        return None
    return cv2.boxPoints(rect)


def _box_grasp(frame: RGBDFrame, mask: np.ndarray, grasp: Grasp2D, z_cam: float, max_opening_px: float,
               params: LiftParams) -> tuple[Grasp2D, float] | None:
    """The whole-box grasp of an open box whose floor ``grasp`` is centred on, or of a rectangular plate:
    (the grasp across the narrow side through the middle, the z of the walls' or the plate's top).

    None when the mask is no box, the box is wider than the gripper opens, or it is no plate (it stands
    ``plate_height`` or more above its support) and no open box either: the mask along the grasp axis,
    within the gripper's reach, does not rise to a wall on both sides of the centre.
    """
    corners = box_outline(mask, params.box_fill)
    if corners is None:
        return None
    vs, us = mask_pixels(mask)
    d = frame.depth[vs, us]
    valid = np.isfinite(d) & (d > 0)
    if valid.sum() < params.min_finger_pixels:
        return None
    us, vs = us[valid], vs[valid]
    heights = back_project(frame, us, vs, d[valid])[:, 2]
    rim = float(np.percentile(heights, params.rim_percentile))
    px_per_m = _pixels_per_metre(frame, z_cam)
    # The open-box test first: it needs no support ring, which takes most of this function's time.
    if not _walls_on_both_sides(frame, us, vs, heights, grasp, z_cam, px_per_m, max_opening_px, params) \
            and rim - _support_height(frame, mask, params) >= params.plate_height:
        return None
    across = across_narrow_side(corners, 2 * params.finger_clearance * px_per_m, grasp.quality)
    return (across, rim) if across.width <= max_opening_px else None


def across_narrow_side(corners: np.ndarray, clearance_px: float, quality: float) -> Grasp2D:
    """The grasp across the narrow side of the rectangle ``corners`` (4, 2) px through its middle, opening to
    that side plus ``clearance_px``."""
    edges = [corners[1] - corners[0], corners[2] - corners[1]]
    narrow = min(edges, key=np.linalg.norm)
    centre = corners.mean(axis=0)
    angle = math.atan2(float(narrow[1]), float(narrow[0]))
    angle += math.pi if angle <= -math.pi / 2 else -math.pi if angle > math.pi / 2 else 0.0  # into (-pi/2, pi/2]
    return Grasp2D((float(centre[0]), float(centre[1])), angle, float(np.linalg.norm(narrow)) + clearance_px, quality)


def _walls_on_both_sides(frame: RGBDFrame, us, vs, heights, grasp: Grasp2D, z_cam: float, px_per_m: float,
                         opening_px: float, params: LiftParams) -> bool:
    """Whether the mask pixels (us, vs) of base-frame ``heights`` along the grasp axis, a finger wide and within
    ``opening_px`` / 2 of the centre, rise more than ``min_finger_depth`` above the centre on both sides of it
    (the grasp is centred on an open box's floor)."""
    centre_z = float(back_project(frame, *grasp.center, z_cam)[2])
    along, across = _axis_coordinates(us, vs, grasp.center, grasp.angle)
    on_axis = (np.abs(across) <= params.finger_width * px_per_m / 2) & (np.abs(along) <= opening_px / 2)
    for side in (on_axis & (along < 0), on_axis & (along > 0)):
        if side.sum() < params.min_finger_pixels \
                or float(np.percentile(heights[side], params.rim_percentile)) - centre_z <= params.min_finger_depth:
            return False
    return True


def _axis_coordinates(us, vs, center, angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Pixels' offsets (px) from ``center`` along the grasp axis at ``angle`` and across it."""
    du, dv = us - center[0], vs - center[1]
    return du * math.cos(angle) + dv * math.sin(angle), -du * math.sin(angle) + dv * math.cos(angle)


def _half_extent_px(mask: np.ndarray, center, angle: float, half_band_px: float) -> float:
    """How far (px) the mask reaches from ``center`` along the grasp axis, within a finger-wide band."""
    vs, us = mask_pixels(mask)
    along, across = _axis_coordinates(us, vs, center, angle)
    band = np.abs(across) <= half_band_px
    return float(np.max(np.abs(along[band]))) + 0.5 if band.any() else 0.0


def _clear_opening(frame: RGBDFrame, mask: np.ndarray, grasp: Grasp2D, opening_px: float, z_cam: float,
                   ceiling: float, params: LiftParams) -> tuple[float, float | None] | None:
    """The widest opening below ``opening_px``, in ``narrowing_step`` steps down to the object's extent plus
    ``finger_clearance`` a side, whose finger floor stays at or below ``ceiling``: (opening px, its floor), or None."""
    px_per_m = _pixels_per_metre(frame, z_cam)
    narrowest = 2 * _half_extent_px(mask, grasp.center, grasp.angle, params.finger_width * px_per_m / 2) \
        + 2 * params.finger_clearance * px_per_m
    if narrowest >= opening_px:
        return None
    step = params.narrowing_step * px_per_m
    for trial in [*np.arange(opening_px - step, narrowest, -step), narrowest]:
        floor = _finger_floor(frame, mask, grasp.center, grasp.angle, float(trial), z_cam, params)
        if floor is None or floor <= ceiling:
            return float(trial), floor
    return None


def lift_grasp(grasp: Grasp2D, frame: RGBDFrame, mask: TargetMask | np.ndarray | None = None,
               max_opening: float = 0.12, params: LiftParams = LiftParams()) -> GraspPose:
    """The top-down grasp pose in the base frame for ``grasp`` (see the module docstring).

    Raises PerceptionError(PerceptionReason.NO_DEPTH) when there is no depth near the centre,
    ("bad_grasp") for a centre outside the image or a grasp without width, ("bad_mask") for a mask of
    another size.
    """
    # The width map is clipped at 0: such a grasp opens the fingers nowhere, and the planner would refuse it.
    if not grasp.width > 0:
        raise PerceptionError(PerceptionReason.BAD_GRASP, f"grasp at ({grasp.center[0]:.0f}, {grasp.center[1]:.0f}) has width "
                                           f"{grasp.width:.1f} px: the fingers would not open; try another grasp")
    m = _mask_of(mask, frame.depth.shape)
    z_cam = centre_depth(frame, grasp.center, m, params)
    box = None if m is None else _box_grasp(frame, m, grasp, z_cam, max_opening * _pixels_per_metre(frame, z_cam), params)
    if box is not None:
        box_grasp, rim = box
        try:
            return _pose(box_grasp, frame, m, centre_depth(frame, box_grasp.center, m, params), rim, max_opening, params,
                         turn=False)
        except PerceptionError as exc:
            if exc.reason != PerceptionReason.FINGERS_BLOCKED:
                raise
            # A neighbour stands where the whole-box grasp's fingers go: the grasp as given may pass beside it.
    return _pose(grasp, frame, m, z_cam, None, max_opening, params, turn=True)


def _turned_clear(frame: RGBDFrame, mask: np.ndarray, grasp: Grasp2D, max_opening_px: float, z_cam: float,
                  ceiling: float, params: LiftParams) -> Grasp2D | None:
    """``grasp`` turned about its centre, the least turn first in ``turn_step`` steps up to a quarter turn, at
    the first angle where some opening (``_clear_opening``) lands both fingers clear of neighbours; else None."""
    steps = int(round(math.pi / 2 / params.turn_step))
    for k in range(1, steps + 1):
        for sign in ((1,) if k == steps else (1, -1)):  # a quarter turn either way is the same grasp
            angle = math.remainder(grasp.angle + sign * k * params.turn_step, math.pi)  # into (-pi/2, pi/2]:
            turned = replace(grasp, angle=angle + math.pi if angle <= -math.pi / 2 else angle, width=max_opening_px)
            clear = _clear_opening(frame, mask, turned, max_opening_px, z_cam, ceiling, params)
            if clear is not None:
                return replace(turned, width=clear[0])
    return None


def _pose(grasp: Grasp2D, frame: RGBDFrame, m: np.ndarray | None, z_cam: float, top_z: float | None,
          max_opening: float, params: LiftParams, turn: bool) -> GraspPose:
    """``lift_grasp`` for one grasp whose centre is ``z_cam`` (m) from the camera; ``top_z`` (base z) replaces
    the depth at the centre as the object's top. With ``turn``, a grasp whose fingers no opening clears is
    turned (``_turned_clear``) before it is refused."""
    u, v = grasp.center
    top = back_project(frame, u, v, z_cam)
    if top_z is not None:
        top[2] = top_z

    half = grasp.width / 2.0
    du, dv = math.cos(grasp.angle) * half, math.sin(grasp.angle) * half
    ends = back_project(frame, np.array([u - du, u + du]), np.array([v - dv, v + dv]), z_cam)
    closing = ends[1] - ends[0]
    opening = float(np.linalg.norm(closing))
    closing[2] = 0.0
    norm = float(np.linalg.norm(closing))
    if norm < 1e-9:
        raise PerceptionError(PerceptionReason.BAD_GRASP, f"grasp axis at ({u:.0f}, {v:.0f}) is parallel to the camera's view "
                                           "and has no direction on the table")
    x_axis = closing / norm
    if math.atan2(x_axis[1], x_axis[0]) <= -math.pi / 2 or math.atan2(x_axis[1], x_axis[0]) > math.pi / 2:
        x_axis = -x_axis
    z_axis = np.array([0.0, 0.0, -1.0])
    y_axis = np.cross(z_axis, x_axis)

    px_per_m = _pixels_per_metre(frame, z_cam)
    opening_px = min(grasp.width, max_opening * px_per_m)
    # Without a mask the strips would hold the object itself.
    floor = None if m is None else _finger_floor(frame, m, grasp.center, grasp.angle, opening_px, z_cam, params)
    ceiling = float(top[2]) - params.min_finger_depth
    if floor is not None and floor > ceiling and not _thin_on_support(frame, m, floor, params):
        narrowed = _clear_opening(frame, m, grasp, opening_px, z_cam, ceiling, params)
        if narrowed is None:
            turned = _turned_clear(frame, m, grasp, max_opening * px_per_m, z_cam, ceiling, params) if turn else None
            if turned is not None:
                return _pose(turned, frame, m, z_cam, top_z, max_opening, params, turn=False)
            raise PerceptionError(PerceptionReason.FINGERS_BLOCKED, f"a finger would land on something {100 * floor:.1f} cm high beside "
                                                     f"the object (its top: {100 * float(top[2]):.1f} cm): try another grasp")
        opening_px, floor = narrowed
        opening = opening_px / px_per_m
    support = floor if floor is not None else _support_height(frame, m, params)
    height = max(0.0, float(top[2]) - support)
    below_top = min(params.depth_fraction * height, params.max_grasp_depth)
    z_grasp = max(float(top[2]) - below_top, support + params.min_clearance)

    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = x_axis, y_axis, z_axis
    T[:3, 3] = [top[0], top[1], z_grasp]
    target_center = None
    if m is not None and m.any():
        vs, us = mask_pixels(m)
        target_center = back_project(frame, us.mean(), vs.mean(), z_cam)
    return GraspPose(T, float(min(opening, max_opening)), target_center, grasp)

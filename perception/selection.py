"""Mask-guided grasp selection (the seed paper's step 3): the best grasps of quality x target mask."""
from __future__ import annotations

import math

import numpy as np

from perception.errors import PerceptionError, PerceptionReason
from perception.metric import angle_difference
from perception.pixels import mask_pixels
from perception.postprocess import find_peaks, grasp_at
from perception.types import Grasp2D, GraspMaps, TargetMask

# Candidates closer than this are the same grasp; small enough that a 3 cm object
# (about 25 px in the workcell camera) still yields several fallbacks.
SELECTION_MIN_DISTANCE_PX = 8
# A candidate this close to a grasp that already failed in the cycle repeats it: about 1.5 cm and 20 degrees.
TRIED_RADIUS_PX = 12.0
TRIED_ANGLE_RAD = math.radians(20.0)
# A mask this elongated (square root of its pixel covariance's eigenvalue ratio) is a long object: a horse, a
# dinosaur, a tool. Whole plain bananas and crocodiles measure 2.8 (a crocodile's mask in 12 % of the plain scenes
# reaches 3), bottles 2.0, compact shapes 1.0-1.6.
LONG_MASK_ELONGATION = 3.0
# How much a long mask's ends are discounted against its middle: a grasp far from the centre of mass of a long
# object meets the torque that turns it in the fingers (household tools slipped at the head end, held at the
# handle near the middle). Set before any run, not tuned.
LONG_MASK_END_DISCOUNT = 0.5


def mask_array(mask: TargetMask | np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """The HxW bool array of ``mask`` (a TargetMask or an array), checked against the maps' shape."""
    array = np.asarray(mask.mask if isinstance(mask, TargetMask) else mask)
    if array.shape != tuple(shape):
        raise PerceptionError(PerceptionReason.BAD_MASK, f"target mask is {array.shape}, grasp maps are {tuple(shape)}: "
                                          "segment the same frame the maps came from")
    return array.astype(bool, copy=False)


def select_grasps(maps: GraspMaps, mask: TargetMask | np.ndarray, k: int = 5,
                  min_distance: int = SELECTION_MIN_DISTANCE_PX, end_discount: float = 0.0) -> list[Grasp2D]:
    """Up to ``k`` distinct grasp peaks of quality x mask, best first; the first is argmax(Q * M).

    ``end_discount`` > 0 (the executive passes LONG_MASK_END_DISCOUNT) weighs a long mask's quality towards
    its middle: x (1 - end_discount (t / h)^2), t a pixel's coordinate along the mask's major axis from its
    centroid, h the largest |t| in the mask; masks less elongated than LONG_MASK_ELONGATION are untouched.
    The grasps' ``quality`` is the weighted one. 0 leaves the network's ranking as it is (evaluate-grasps
    measures the network).

    Raises PerceptionError(PerceptionReason.NO_GRASP_IN_MASK) when the mask is empty or the
    network gives every masked pixel zero quality (e.g. the object lies
    outside the network's crop).
    """
    m = mask_array(mask, maps.quality.shape)
    vs, us = mask_pixels(m)
    if len(vs) == 0:
        raise PerceptionError(PerceptionReason.NO_GRASP_IN_MASK, "target mask is empty: select the target again")
    # Work on the mask's bounding box only: a few thousand pixels instead of the whole image.
    v0, v1, u0, u1 = vs.min(), vs.max() + 1, us.min(), us.max() + 1
    masked = np.where(m[v0:v1, u0:u1], maps.quality[v0:v1, u0:u1], 0.0).astype(np.float32)
    if end_discount > 0:
        masked = (masked * middle_weight(vs, us, (v0, v1, u0, u1), end_discount)).astype(np.float32)
    if not masked.max() > 0:
        raise PerceptionError(PerceptionReason.NO_GRASP_IN_MASK, f"no grasp quality inside the target mask (box u {u0}..{u1 - 1}, "
                                                  f"v {v0}..{v1 - 1}): is the target inside the network's crop?")
    peaks = find_peaks(masked, min_distance=min_distance, threshold=0.0, max_peaks=k)
    return [grasp_at(maps, int(u + u0), int(v + v0), quality=masked[v, u]) for u, v in peaks]


def middle_weight(vs: np.ndarray, us: np.ndarray, box: tuple[int, int, int, int], end_discount: float) -> np.ndarray:
    """The weight 1 - end_discount (t / h)^2 over ``box`` (v0, v1, u0, u1) of the mask with pixels ``vs, us``,
    or 1 where the mask is less elongated than LONG_MASK_ELONGATION (see ``select_grasps``)."""
    if len(vs) <= 10:  # too few pixels for an axis
        return np.float64(1.0)
    mean_u, mean_v = us.mean(), vs.mean()
    pixels = np.stack([us - mean_u, vs - mean_v], axis=1).astype(np.float64)
    eigenvalues, eigenvectors = np.linalg.eigh(pixels.T @ pixels / len(pixels))  # ascending
    if np.sqrt(eigenvalues[1] / max(eigenvalues[0], 1e-9)) < LONG_MASK_ELONGATION:
        return np.float64(1.0)
    major = eigenvectors[:, 1]
    half_length = max(1.0, float(np.abs(pixels @ major).max()))
    v0, v1, u0, u1 = box
    rows, cols = np.mgrid[v0:v1, u0:u1]
    t = (cols - mean_u) * major[0] + (rows - mean_v) * major[1]
    return 1.0 - end_discount * np.clip((t / half_length) ** 2, 0.0, 1.0)


def repeats(grasp: Grasp2D, tried: list[Grasp2D], radius_px: float = TRIED_RADIUS_PX,
            angle_rad: float = TRIED_ANGLE_RAD) -> bool:
    """Whether ``grasp`` is one of ``tried`` again: centre within ``radius_px`` and axis within ``angle_rad``."""
    return any(math.dist(grasp.center, old.center) <= radius_px and angle_difference(grasp.angle, old.angle) <= angle_rad
               for old in tried)


def tried_last(candidates: list[Grasp2D], tried: list[Grasp2D]) -> list[Grasp2D]:
    """``candidates`` with those that repeat a grasp in ``tried`` moved to the end, each group in its order.

    A retry after a failed grasp sees an object that has often hardly moved; the network's best candidate is
    then the grasp that just failed.
    """
    repeated = [repeats(g, tried) for g in candidates]
    return [g for g, r in zip(candidates, repeated) if not r] + [g for g, r in zip(candidates, repeated) if r]

"""Finishing: from the chosen object's working-resolution region to the mask the caller gets.

Holes that are not real are filled (sensor drop-outs, noise, a container's inside), the mask is
scored (how much of its outline lies on real edges, how compact it is), brought back to camera
resolution, and trimmed of the camera pixels that lie on the table in the camera's own depth: the
working resolution blurs the outline by a camera pixel or two, a sizeable share of a small object.
"""
from __future__ import annotations

import cv2
import numpy as np

from hardware.types import RGBDFrame
from perception.pixels import holes
from perception.segmentation.container import container_insides
from perception.segmentation.inputs import SegmentationParams
from perception.segmentation.region import Region
from perception.segmentation.scene import Scene, denoised_depth, plane_coordinate, unit_rays


def fill_holes(scene: Scene, region: Region, params: SegmentationParams) -> Region:
    """Fill holes that are sensor drop-outs, a few pixels of noise, or a container's inside seen from its rim;
    keep real ones (a tape's inside, what shows of the table between an object's parts)."""
    labels, area = holes(region.mask)
    hole = labels > 0
    if not np.any(hole):
        return region
    no_depth = ~scene.valid[region.rows, region.cols]
    # Labels that are no hole have area 0: small, so filled, never open.
    small = area <= params.max_hole_area
    all_missing = np.bincount(labels[no_depth], minlength=len(area)) == area
    fill = small | all_missing
    fill |= container_insides(scene, region, labels, area, ~fill, params)
    return Region(region.mask | (hole & fill[labels]), region.i0, region.j0)


def mask_score(scene: Scene, region: Region) -> float:
    """Half edge agreement (boundary pixels not linked to a neighbour outside the region),
    half solidity (area over convex hull area)."""
    mask = np.pad(region.mask, 1)
    padded_rows = slice(region.i0 - 1, region.i0 + region.mask.shape[0] + 1)
    padded_cols = slice(region.j0 - 1, region.j0 + region.mask.shape[1] + 1)
    lx = _window(scene.link_x, padded_rows, slice(padded_cols.start, padded_cols.stop - 1))
    ly = _window(scene.link_y, slice(padded_rows.start, padded_rows.stop - 1), padded_cols)
    leak = np.zeros_like(mask)
    leak[:, :-1] |= lx & mask[:, :-1] & ~mask[:, 1:]
    leak[:, 1:] |= lx & mask[:, 1:] & ~mask[:, :-1]
    leak[:-1] |= ly & mask[:-1] & ~mask[1:]
    leak[1:] |= ly & mask[1:] & ~mask[:-1]
    interior = mask[1:-1, 1:-1] & mask[:-2, 1:-1] & mask[2:, 1:-1] & mask[1:-1, :-2] & mask[1:-1, 2:]
    n_boundary = max(1, int(np.count_nonzero(region.mask)) - int(np.count_nonzero(interior)))
    agreement = 1.0 - np.count_nonzero(leak) / n_boundary
    ii, jj = np.nonzero(region.mask)
    hull = cv2.convexHull(np.stack([jj, ii], axis=1).astype(np.int32))
    # The hull through pixel centres misses half a pixel all round.
    hull_area = cv2.contourArea(hull) + 0.5 * cv2.arcLength(hull, True) + 1.0
    solidity = min(1.0, ii.size / hull_area)
    return 0.5 * max(0.0, agreement) + 0.5 * solidity


def _window(array: np.ndarray, rows: slice, cols: slice) -> np.ndarray:
    """array[rows, cols] where the slices may reach one past any edge; outside reads as False."""
    out = np.zeros((rows.stop - rows.start, cols.stop - cols.start), array.dtype)
    r0, c0 = max(rows.start, 0), max(cols.start, 0)
    r1, c1 = min(rows.stop, array.shape[0]), min(cols.stop, array.shape[1])
    if r1 > r0 and c1 > c0:
        out[r0 - rows.start : r1 - rows.start, c0 - cols.start : c1 - cols.start] = array[r0:r1, c0:c1]
    return out


def to_camera_resolution(region: Region, height: int, width: int, scale: int) -> np.ndarray:
    """The camera-resolution mask. Working pixel j sampled camera pixel s*j, so camera pixel x lies at
    working coordinate x / s: interpolate there (a plain repeat would shift the mask by half a block)."""
    s = scale
    mask = np.zeros((height, width), bool)
    if s == 1:
        mask[region.rows, region.cols] = region.mask
        return mask
    u0, v0 = region.j0 * s, region.i0 * s
    u1, v1 = min(width, (region.j0 + region.mask.shape[1]) * s), min(height, (region.i0 + region.mask.shape[0]) * s)
    to_working = np.array([[1.0 / s, 0.0, 0.0], [0.0, 1.0 / s, 0.0]])
    block = cv2.warpAffine(
        region.mask.astype(np.float32), to_working, (u1 - u0, v1 - v0),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderMode=cv2.BORDER_CONSTANT,
    )
    mask[v0:v1, u0:u1] = block >= 0.5
    return mask


def trim_to_foreground(scene: Scene, frame: RGBDFrame, mask: np.ndarray, params: SegmentationParams) -> np.ndarray:
    """Drop the mask's camera pixels that lie on the table: the working resolution blurs the outline
    by a camera pixel or two, which on a small object is a sizeable share of its area."""
    if params.scale == 1 or not np.any(mask):
        return mask
    x, y, w, h = cv2.boundingRect(mask.astype(np.uint8))
    depth = denoised_depth(np.asarray(frame.depth[y : y + h, x : x + w], dtype=np.float32), params)
    ray_x, ray_y = unit_rays(frame.K, np.arange(x, x + w), np.arange(y, y + h))
    height = plane_coordinate(scene.T_plane_camera, 2, depth, ray_x, ray_y)
    table = height <= params.foreground_height  # NaN (no depth) compares False: kept
    trimmed = mask.copy()
    trimmed[y : y + h, x : x + w] &= ~table
    return trimmed

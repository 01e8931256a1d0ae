"""Separation: where one grown region holds more than one object of one colour, cut it.

Region growth joins what looks like one surface, and two objects of one colour can look like one:
two boxes touching corner to corner (split at the neck, for every prompt), or a look-alike lying a
pixel or two beside the clicked object, which the gap rule of growth joined across table (left out,
for a click only: a box prompt's box already bounds its object). A ring broken at two thin places
closes round a patch of table, and stays one object.
"""
from __future__ import annotations

import cv2
import numpy as np

from perception.segmentation.inputs import SegmentationParams, gap_kernel
from perception.segmentation.region import Region
from perception.segmentation.scene import Scene


def split_at_necks(region: Region, params: SegmentationParams) -> list[Region]:
    """Objects of one colour that touch over a narrow neck (two boxes corner to corner) come apart:
    the blobs that survive an opening wider than the neck, each with the pixels nearest to it.
    Thin parts (legs, tails, a tape's ring) vanish in the opening and stay with their nearest blob."""
    p = params
    neck_kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * p.neck_radius + 1,) * 2)
    mask = region.mask.astype(np.uint8)
    opened = cv2.morphologyEx(mask, cv2.MORPH_OPEN, neck_kernel)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(opened, connectivity=8)
    area = int(np.count_nonzero(mask))
    min_area = max(p.neck_min_area, p.neck_min_fraction * area)
    big = [k for k in range(1, count) if stats[k, cv2.CC_STAT_AREA] >= min_area]
    if len(big) < 2:
        return [region]
    # Only blobs joined by a neck split; pieces apart already (joined across an occluder) stay one object.
    _, pieces = cv2.connectedComponents(mask, connectivity=8)
    piece_of = [pieces[tuple(np.argwhere(labels == k)[0])] for k in big]
    big = [k for k, piece in zip(big, piece_of) if piece_of.count(piece) >= 2]
    if len(big) < 2:
        return [region]
    not_blob = np.ones_like(mask)
    for k in big:
        not_blob[labels == k] = 0
    _, nearest = cv2.distanceTransformWithLabels(not_blob, cv2.DIST_L2, 3, labelType=cv2.DIST_LABEL_CCOMP)
    blobs = []
    for k in big:
        i, j = np.argwhere(labels == k)[0]
        blobs.append(Region(region.mask & (nearest == nearest[i, j]), region.i0, region.j0))
    return blobs


def without_gap_neighbours(scene: Scene, region: Region, seed: tuple[int, int], params: SegmentationParams) -> Region:
    """The clicked object without a neighbour of its colour that lies a pixel or two away.

    The gap rule joins an object's own pieces across a crease or a thin dip; it joins just as well a
    second object of the same colour lying beside the first (two bananas, two bottles of a cluttered
    scene), and the grasp may then go to the neighbour. An object-sized piece of the mask whose
    separation from the clicked piece is table, not something standing higher, is such a neighbour,
    and so are the object-sized pieces beside it; pieces apart across an occluder stay. Only for a
    click: a box prompt's box already bounds its object. Two pieces that close round a patch of table
    are one ring (a tape seen from above, broken at two thin places), not two objects.
    """
    p = params
    bridge = gap_kernel(p)
    mask = region.mask.astype(np.uint8)
    count, pieces, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if count <= 2:
        return region
    min_area = max(p.neck_min_area, p.neck_min_fraction * int(np.count_nonzero(mask)))
    big = [k for k in range(1, count) if stats[k, cv2.CC_STAT_AREA] >= min_area]
    if len(big) < 2:
        return region
    # Every pixel of the mask goes with its nearest object-sized piece (legs, tips, specks included).
    distance = [cv2.distanceTransform((pieces != k).astype(np.uint8), cv2.DIST_L2, 3) for k in big]
    owner = np.asarray(big)[np.argmin(distance, axis=0)]
    clicked = int(owner[seed[0] - region.i0, seed[1] - region.j0])
    height = scene.height[region.rows, region.cols]
    top = float(np.percentile(height[mask.astype(bool)], 95))  # the object's top, not a speck above it
    grown = {k: cv2.dilate((pieces == k).astype(np.uint8), bridge).astype(bool) for k in big}
    bridged_pieces: dict[int, tuple[np.ndarray, int]] = {}

    def bridged(k: int) -> tuple[np.ndarray, int]:
        # A ring breaks wider at its thin sides than the gap that joined it: bridge twice the gap. Only
        # needed for pieces across table from another, so made on first use.
        if k not in bridged_pieces:
            piece = cv2.dilate(grown[k].astype(np.uint8), bridge).astype(bool)
            bridged_pieces[k] = piece, enclosed_area(piece)
        return bridged_pieces[k]

    def across_table(a: int, b: int) -> bool:
        between = grown[a] & grown[b] & (mask == 0)
        if not np.any(between) or float(np.mean(height[between] > top + p.occluder_height)) >= 0.5:
            return False
        # Only table that the two close round together counts: a whole ring (a second tape) has its own.
        (piece_a, holes_a), (piece_b, holes_b) = bridged(a), bridged(b)
        closed = enclosed_area(piece_a | piece_b) - holes_a - holes_b
        return closed < p.ring_hole_fraction * min(stats[a, cv2.CC_STAT_AREA], stats[b, cv2.CC_STAT_AREA])

    neighbours = [k for k in big if k != clicked and across_table(clicked, k)]
    frontier = list(neighbours)
    while frontier:
        a = frontier.pop()
        for k in big:
            if k != clicked and k not in neighbours and across_table(a, k):
                neighbours.append(k)
                frontier.append(k)
    if not neighbours:
        return region
    return Region(region.mask & ~np.isin(owner, neighbours), region.i0, region.j0)


def enclosed_area(mask: np.ndarray) -> int:
    """Pixels that ``mask`` surrounds: the holes its outline closes, not reachable from outside it."""
    outside = np.pad(~mask, 1, constant_values=True).astype(np.uint8)
    fill = np.zeros((outside.shape[0] + 2, outside.shape[1] + 2), np.uint8)
    cv2.floodFill(outside, fill, (0, 0), 1, 0, 0, 4 | cv2.FLOODFILL_MASK_ONLY | (1 << 8))
    return int(np.count_nonzero(outside[1:-1, 1:-1]) - np.count_nonzero(fill[2:-2, 2:-2]))

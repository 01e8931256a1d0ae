"""The container rule: a cup, a bowl or an open box is one object, floor, walls and rim together.

Seen from above, a container's floor and its rim are different surfaces (a depth step apart), so
growth gives them as two objects. Two cases bring them together, both on the same evidence, that
the rim stands above the floor by ``container_rise`` and has its colour (``container_chroma``):

- a click on the floor: the floor region lies enclosed in the rim's object, which the click then
  means as well (``with_container``);
- the finishing's hole fill: a hole in a mask that stands above the table but below the mask, in its
  colour, is a container's inside seen from its rim, and is filled (``container_insides``), while a
  hole that shows the table (a tape's inside) stays open.
"""
from __future__ import annotations

import cv2
import numpy as np

from perception.pixels import holes
from perception.segmentation.growth import object_at
from perception.segmentation.inputs import SegmentationParams
from perception.segmentation.parts import chroma_distance
from perception.segmentation.region import Region
from perception.segmentation.scene import Scene


def with_container(scene: Scene, region: Region, params: SegmentationParams) -> Region:
    """A click inside a cup, a bowl or an open box lands on its floor, a region the rim encloses: the
    object is the whole container. The region is the floor when the object that most of a thin band
    around it belongs to encloses it, stands above it and has its colour; the result is that object
    and the region together."""
    p = params
    labels = scene.parts.labels
    inside = np.zeros(labels.shape, bool)
    inside[region.rows, region.cols] = region.mask
    size = 2 * p.container_band + 1
    band = cv2.dilate(inside.astype(np.uint8), np.ones((size, size), np.uint8)).astype(bool) & ~inside
    band_labels = labels[band]
    if band_labels.size == 0 or not np.any(band_labels > 0):
        return region
    wall = int(np.bincount(band_labels[band_labels > 0]).argmax())
    on_wall = band & (labels == wall)
    # cheap tests first (most clicks are not inside anything): the wall's band pixels above the region, alike
    if (np.median(scene.height[on_wall]) - np.median(scene.height[inside]) < p.container_rise
            or chroma_distance(scene.parts, labels[inside], labels[on_wall]) > p.container_chroma):
        return region
    i, j = (int(v) for v in np.argwhere(on_wall)[0])
    rim = object_at(scene, wall, (i, j), p)
    rim_full = np.zeros(labels.shape, bool)
    rim_full[rim.rows, rim.cols] = rim.mask
    rim_full &= ~inside
    # enclosed: the region lies in a hole of the rim object's mask (closed over a pixel's gap: thin walls)
    hole = holes(_closed(rim_full))[0] > 0
    enclosed = np.mean(hole[inside]) >= p.container_enclosed
    rises = np.median(scene.height[band & rim_full]) - np.median(scene.height[inside]) >= p.container_rise
    alike = chroma_distance(scene.parts, labels[inside], labels[rim_full]) <= p.container_chroma
    if not (enclosed and rises and alike):
        return region
    whole = inside | rim_full
    rows, cols = np.nonzero(whole)
    i0, j0 = int(rows.min()), int(cols.min())
    return Region(whole[i0: rows.max() + 1, j0: cols.max() + 1], i0, j0)


def container_insides(
    scene: Scene, region: Region, hole_labels: np.ndarray, area: np.ndarray, open_holes: np.ndarray,
    params: SegmentationParams,
) -> np.ndarray:
    """Flag per hole label: of the ``open_holes`` (flags per label) of the region's holes (``hole_labels``
    over the region's window, ``area`` pixels per label), those that are a container's inside seen from
    its rim. A ring whose inside stands above the table but below the ring, in its colour, is one object
    (a cup seen from its rim); one whose inside shows the table has a real hole (a tape), one whose inside
    is higher carries another object (something standing on it)."""
    raised = scene.foreground[region.rows, region.cols]
    height = scene.height[region.rows, region.cols]
    parts = scene.parts.labels[region.rows, region.cols]
    ring_height, ring_parts = np.median(height[region.mask]), parts[region.mask]
    count = len(area)
    inside = np.zeros(count, bool)
    for k in np.flatnonzero((np.bincount(hole_labels[raised], minlength=count) >= params.raised_hole_fraction * area)
                            & open_holes):
        hole = hole_labels == k
        if (np.median(height[hole]) <= ring_height - params.container_rise
                and chroma_distance(scene.parts, parts[hole], ring_parts) <= params.container_chroma):
            inside[k] = True
    return inside


def container_floor(scene: Scene, region: Region, params: SegmentationParams) -> np.ndarray:
    """The region's pixels (over its window) that are a container's inside: enclosed by the region's top
    (its pixels within ``container_rise`` of its highest), at least that much below it, in a hole of the top
    that the region fills (``container_enclosed`` of it). Empty for a solid object, whose top encloses
    nothing lower, and for a tape, whose hole shows the table and is not in its mask."""
    height = scene.height[region.rows, region.cols]
    inside = np.zeros(region.mask.shape, bool)
    heights = height[region.mask & np.isfinite(height)]
    if heights.size == 0:
        return inside
    top = float(np.percentile(heights, 95))
    pieces, area = holes(_closed(region.mask & (height >= top - params.container_rise)))
    in_mask = np.bincount(pieces[(pieces > 0) & region.mask], minlength=len(area))
    filled = in_mask >= params.container_enclosed * np.maximum(area, 1)
    return (pieces > 0) & region.mask & filled[pieces]


def _closed(mask: np.ndarray) -> np.ndarray:
    """``mask`` closed over a pixel's gap, so that a thin wall's outline encloses what it holds."""
    return cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8)).astype(bool)

"""Side walls: give an object back the walls that the part graph cut from its top.

Seen from above, an object's side walls are steep in the image: their height changes fast from one
working pixel to the next, so the graph's depth-continuity test cuts them from the top, and growth
keeps steep parts reached by climbing out (they may be the side of something standing on the
object). They are taken back here, after growth, by where they lie: under the object's footprint on
the plane and no higher than its top, which a neighbouring object's pixels (or the table's) are not.
"""
from __future__ import annotations

import cv2
import numpy as np

from perception.segmentation.inputs import SegmentationParams
from perception.segmentation.parts import steep_pixels
from perception.segmentation.region import Region
from perception.segmentation.scene import Scene, plane_coordinate


def take_walls(scene: Scene, region: Region, params: SegmentationParams) -> Region:
    """Add the foreground pixels next to the region that lie under its footprint on the plane and
    not above its top: the object's visible side walls, cut from the top by the depth-continuity test."""
    p = params
    rows, cols = region.rows, region.cols
    h = scene.height[rows, cols]
    depth = scene.depth[rows, cols]
    x = plane_coordinate(scene.T_plane_camera, 0, depth, scene.ray_x[cols], scene.ray_y[rows])
    y = plane_coordinate(scene.T_plane_camera, 1, depth, scene.ray_x[cols], scene.ray_y[rows])
    inner = region.mask
    top = float(np.max(h[inner])) + p.wall_height_tolerance

    cell = p.footprint_margin
    ox, oy = float(np.min(x[inner])) - 2 * cell, float(np.min(y[inner])) - 2 * cell
    gx = np.round((x[inner] - ox) / cell).astype(np.int32)
    gy = np.round((y[inner] - oy) / cell).astype(np.int32)
    grid = np.zeros((int(gy.max()) + 3, int(gx.max()) + 3), np.uint8)
    cv2.fillConvexPoly(grid, cv2.convexHull(np.stack([gx, gy], axis=1)), 1)
    grid = cv2.dilate(grid, np.ones((3, 3), np.uint8))  # the hull of pixel centres falls short of the edge

    candidates = scene.foreground[rows, cols] & ~inner & (h <= top) & steep_pixels(h, p.wall_slope)
    ci, cj = np.nonzero(candidates)
    cx = np.round((x[ci, cj] - ox) / cell).astype(np.int32)
    cy = np.round((y[ci, cj] - oy) / cell).astype(np.int32)
    inside = (cx >= 0) & (cy >= 0) & (cx < grid.shape[1]) & (cy < grid.shape[0])
    under = np.zeros(inside.shape, bool)
    under[inside] = grid[cy[inside], cx[inside]] > 0
    grown = inner.astype(np.uint8)
    grown[ci[under], cj[under]] = 1
    fill = np.zeros((grown.shape[0] + 2, grown.shape[1] + 2), np.uint8)
    i, j = np.argwhere(inner)[0]
    cv2.floodFill(grown, fill, (int(j), int(i)), 1, 0, 0, 4 | cv2.FLOODFILL_MASK_ONLY | (1 << 8))
    return Region(fill[1:-1, 1:-1].astype(bool) | inner, region.i0, region.j0)

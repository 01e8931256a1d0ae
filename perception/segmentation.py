"""Promptable segmentation of one object in an RGB-D frame, without learned weights.

A click becomes a ``PointPrompt(u, v)``, a detector box a ``BoxPrompt(u0, v0, u1, v1)``;
``segment(frame, prompt)`` returns the ``TargetMask`` of that one object.

The method works on geometry and colour (it stands in for the seed paper's MobileSAMv2,
whose weights cannot be had here):

1. Height of every pixel above the support plane: the table z = 0 of the robot base
   frame seen through ``frame.T_base_camera``; when that plane does not carry the scene
   (an image without a known camera pose, e.g. Cornell), a RANSAC plane fit on the depth.
2. Foreground = higher than the depth noise above the plane.
3. A pixel graph over the foreground whose links join 4-neighbours that are depth-continuous
   and colour-similar, with creases (height dips between two rounded objects that touch) cut
   out; its components are "parts": pieces of surface of one colour without depth steps.
4. Parts are merged into objects: a neighbouring part joins when its chromaticity matches
   (shading changes brightness, not chromaticity), their boundary is partly depth-continuous,
   and it is neither well above behind a depth step (an object standing on this one), nor a
   steep wall reached by climbing (the side of such an object), nor a large surface well below
   (the object underneath). Pieces of the object split apart by something standing on it, or
   by a gap of a pixel or two, are joined when they lie at the object's height; for a box
   prompt, same-coloured parts at that height inside the box join as well. Objects of one
   colour that touch over a narrow neck are split at the neck.
5. Point prompt: the object of the clicked part, less any object-sized piece that the gap rule
   joined across table (a look-alike lying beside it, as in a cluttered scene). A click inside a
   cup, a bowl or an open box finds its floor, which the rim encloses: when the object around it
   encloses it, stands above it and has its colour, the prompt means the whole container. Box prompt: of
   the objects of the parts with most pixels in the box, the one whose extent matches the box best, or,
   when the prompt carries a detector's votes, of those that fit in the box the one they favour.
   Side walls, steep in the image and therefore cut from the top by the continuity test, are taken
   back when they lie under the object's footprint on the plane and not above its highest point.
6. Small holes (sensor holes, noise) are filled, and so is a hole that stands above the table but
   below the mask, in its colour (a cup's inside seen from its rim; a tape's inside shows the table,
   something standing on the object is higher), the mask is brought back to camera
   resolution, where its pixels that lie on the table in the camera's own depth are dropped
   (the working resolution blurs the outline by a pixel or two), and the score rates how much
   of the mask boundary lies on real edges and how compact the mask is.

The work is done at a reduced resolution (``SegmentationParams.scale``) to stay within a
few milliseconds on a small CPU.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from hardware.types import RGBDFrame
from perception.errors import PerceptionError, PerceptionReason
from perception.types import TargetMask


@dataclass(frozen=True)
class PointPrompt:
    """A click on the camera image at pixel (u, v) = (column, row)."""

    u: float
    v: float


@dataclass(frozen=True)
class BoxPrompt:
    """A box on the camera image, corners (u0, v0) top-left and (u1, v1) bottom-right, in pixels.
    A box reaching past the image edge is clipped to the image; one entirely outside is a bad prompt.

    ``votes``, optional: (N, 3) rows (u, v, p), the probability p that the object at camera pixel (u, v) is
    the one boxed (a detector's cells: ``Detection.votes``). A detector's box is loose and often holds the
    object another lies on; with votes, of the objects that fit in the box the one they favour is taken,
    else the one that fits the box best.
    """

    u0: float
    v0: float
    u1: float
    v1: float
    votes: np.ndarray | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class SegmentationParams:
    """Tuning of the depth-and-colour segmenter. Lengths in metres, pixels of the working image."""

    scale: int = 2  # camera pixels per working pixel along each axis
    foreground_height: float = 0.005  # above the plane: beyond the depth noise of the sensor
    edge_height: float = 0.006  # height step between neighbouring working pixels that cuts the graph
    edge_colour: float = 40.0  # RGB distance (sum over channels, 0-255 units) between neighbours that cuts the graph
    crease_radius: int = 4  # working px: half the width of the creases looked for
    crease_depth: float = 0.006  # m a crease lies below the surfaces on both sides of it
    click_radius: int = 3  # a click this close (working px) to an object still selects it
    wall_reach: int = 12  # how far (working px) a visible side wall can extend from the object's top
    footprint_margin: float = 0.002  # m added around the footprint when taking side walls back
    wall_height_tolerance: float = 0.003  # m a wall pixel may exceed the region's highest point (noise)
    wall_slope: float = 0.003  # m per working px on both sides of a pixel: steep like a wall seen from above
    merge_chroma: float = 0.05  # chromaticity distance (r, g, b over their sum) within one object's parts
    merge_brightness: float = 2.5  # brightness ratio between one object's parts (shading of facets and walls)
    merge_step: float = 0.012  # m height step across a boundary still counted as continuous
    merge_rise: float = 0.018  # m a merged part may stand above the prompted part (more: an object on top)
    rise_continuity: float = 0.6  # boundary fraction without a step that lets a higher part join (a neck, a head)
    rise_max_area: int = 250  # working px: a larger higher part is the top of an object standing on this one
    merge_drop: float = 0.018  # m a large flat part may lie below it (more: the object underneath)
    merge_flat_area: int = 40  # working px: parts this large are surfaces, smaller ones walls and specks
    wall_fraction: float = 0.5  # share of steep pixels that makes a large part a wall
    occluder_height: float = 0.008  # m above the object: something standing on it; height tolerance of its pieces
    occluder_reach: int = 30  # working px around the object searched for its pieces beyond occluders
    occluder_rounds: int = 2  # searches for pieces beyond occluders (each may reveal more occluders)
    neck_radius: int = 3  # working px: objects touching over a narrower neck are split
    neck_min_area: int = 30  # working px a blob needs to count as an object of its own
    neck_min_fraction: float = 0.2  # and this share of the region
    ring_hole_fraction: float = 0.25  # of the smaller piece: table that two pieces close round makes them one ring
    gap: int = 2  # working px of background an object's pieces may be apart
    max_hole_area: int = 6  # working px; larger holes are real (a ring's inside, another object)
    raised_hole_fraction: float = 0.9  # of a hole's pixels above the table: the inside of a container, filled
    container_band: int = 2  # working px around a clicked region where the rim enclosing it is looked for
    container_enclosed: float = 0.85  # share of the region inside the rim object's outline: the region is its floor
    container_rise: float = 0.01  # m the rim stands above the floor at least
    container_chroma: float = 0.1  # chromaticity distance between a container's floor and its rim (shading, texture)
    box_candidates: int = 4  # objects compared with the box: those of the parts with most pixels in it
    box_part_inside: float = 0.8  # fraction of a part's pixels inside the box (with margin) to count as in it
    box_outside: float = 0.05  # share of an object's pixels beyond the box margin that disqualifies it
    box_min_fit: float = 0.08  # box IoU below which an object inside the box is a speck, not the boxed object
    box_margin: float = 0.1  # fraction of the box size a box-prompted mask may extend beyond the box
    box_vote_prior: float = 4.0  # votes of probability 0 added to each object's: a few cells do not outvote many
    plane: str = "auto"  # "auto": known table plane when it carries the scene, else fit; "known"; "fit"
    plane_min_support: float = 0.2  # fraction of pixels within plane_tolerance for the known plane to count
    plane_tolerance: float = 0.008  # m
    ransac_iterations: int = 64
    ransac_samples: int = 3000


_PLANE_MODES = ("auto", "known", "fit")


class Segmenter:
    """Depth-and-colour promptable segmenter; holds its parameters and structuring elements.
    ``segment`` keeps no state between calls (safe to call from a worker thread)."""

    def __init__(self, params: SegmentationParams | None = None):
        self.params = params or SegmentationParams()
        if self.params.plane not in _PLANE_MODES:
            raise PerceptionError(
                PerceptionReason.BAD_PARAMETERS,
                f"SegmentationParams.plane={self.params.plane!r}: use one of {', '.join(_PLANE_MODES)}",
            )
        if self.params.scale < 1:
            raise PerceptionError(
                PerceptionReason.BAD_PARAMETERS, f"SegmentationParams.scale={self.params.scale}: use an integer >= 1"
            )
        self._neck_kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * self.params.neck_radius + 1,) * 2)
        self._gap_kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * self.params.gap + 1,) * 2)
        self._crease_kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * self.params.crease_radius + 1,) * 2)

    # ----------------------------------------------------------------- public
    def segment(self, frame: RGBDFrame, prompt: PointPrompt | BoxPrompt) -> TargetMask:
        """The mask of the object the prompt designates.

        Raises PerceptionError: ``bad_prompt`` (outside the image, empty box, unknown prompt type),
        ``bad_frame`` (malformed arrays), ``no_object_at_point`` (a click on the table or background),
        ``no_object_in_box`` (nothing above the table inside the box), ``no_plane`` (no support plane found).
        """
        height, width = _check_frame(frame)
        _check_prompt(prompt, width, height)
        scene = self._prepare(frame)
        if isinstance(prompt, PointPrompt):
            region = self._point_region(scene, prompt)
        else:
            region = self._box_region(scene, prompt)
        region = self._fill_small_holes(scene, region)
        score = self._score(scene, region)
        if isinstance(prompt, BoxPrompt):
            score *= _box_iou(region.bbox(), self._working_box(scene, prompt))
        mask = self._to_camera_resolution(region, height, width)
        mask = self._trim_to_foreground(scene, frame, mask)
        kind = "point" if isinstance(prompt, PointPrompt) else "box"
        if not mask.any():  # a speck of a few working pixels that the camera's own depth puts on the table
            if kind == "point":
                raise PerceptionError(PerceptionReason.NO_OBJECT_AT_POINT, f"click ({prompt.u:.0f}, {prompt.v:.0f}): "
                                      "nothing stands above the table there; click on an object")
            raise PerceptionError(PerceptionReason.NO_OBJECT_IN_BOX, "nothing stands above the table in the box")
        return TargetMask(mask=mask, score=float(np.clip(score, 0.0, 1.0)), prompt=kind)

    # ---------------------------------------------------------- preparation
    def _prepare(self, frame: RGBDFrame) -> "_Scene":
        p = self.params
        s = p.scale
        depth = _denoised_depth(_subsample(np.asarray(frame.depth, dtype=np.float32), s))
        valid = np.isfinite(depth)
        # The working pixel (j, i) is the camera pixel (s*j, s*i).
        ray_x, ray_y = _unit_rays(frame.K, np.arange(depth.shape[1]) * s, np.arange(depth.shape[0]) * s)

        T_plane_camera = None
        if p.plane in ("auto", "known"):
            T_plane_camera = _known_plane(frame.T_base_camera)
            if T_plane_camera is None and p.plane == "known":
                raise PerceptionError(
                    PerceptionReason.NO_PLANE, "frame.T_base_camera is not a finite rigid pose: cannot use the table plane z = 0"
                )
        if T_plane_camera is not None:
            h = _plane_coordinate(T_plane_camera, 2, depth, ray_x, ray_y)
            if p.plane == "auto":
                support = np.count_nonzero(np.abs(h) < p.plane_tolerance) / max(1, np.count_nonzero(valid))
                if support < p.plane_min_support:
                    T_plane_camera = None
        if T_plane_camera is None:
            T_plane_camera = self._fit_plane(depth, valid, ray_x, ray_y)
            h = _plane_coordinate(T_plane_camera, 2, depth, ray_x, ray_y)

        foreground = h > p.foreground_height  # NaN compares False: no depth, no foreground
        # The graph is built only around the foreground (with room for the crease filter).
        rows, cols = foreground.shape
        fj, fi, fw, fh = cv2.boundingRect(foreground.astype(np.uint8))
        m = p.crease_radius + 1
        r0, r1 = max(0, fi - m), max(min(rows, fi + fh + m), max(0, fi - m) + 1)
        c0, c1 = max(0, fj - m), max(min(cols, fj + fw + m), max(0, fj - m) + 1)
        crop = (slice(r0, r1), slice(c0, c1))
        hc, fg = h[crop], foreground[crop]
        rgb = cv2.medianBlur(_subsample(np.asarray(frame.rgb), s)[crop], 3)
        # Creases (the height dips between two rounded objects that touch) separate objects of one colour.
        filled = np.where(fg, hc, np.float32(0.0))
        crease = cv2.morphologyEx(filled, cv2.MORPH_BLACKHAT, self._crease_kernel) > p.crease_depth
        nodes = fg & ~crease
        # Links between 4-neighbours: both nodes, depth-continuous, colour-similar.
        lx = _links(hc[:, 1:], hc[:, :-1], rgb[:, 1:], rgb[:, :-1], p) & nodes[:, 1:] & nodes[:, :-1]
        ly = _links(hc[1:], hc[:-1], rgb[1:], rgb[:-1], p) & nodes[1:] & nodes[:-1]
        graph = np.zeros((2 * nodes.shape[0] - 1, 2 * nodes.shape[1] - 1), np.uint8)
        graph[0::2, 0::2] = nodes
        graph[0::2, 1::2] = lx
        graph[1::2, 0::2] = ly
        count, crop_labels = cv2.connectedComponents(graph, connectivity=4, ltype=cv2.CV_32S)
        crop_labels = crop_labels[0::2, 0::2]
        labels = np.zeros((rows, cols), np.int32)
        labels[crop] = crop_labels
        link_x = np.zeros((rows, cols - 1), bool)
        link_x[r0:r1, c0 : c1 - 1] = lx
        link_y = np.zeros((rows - 1, cols), bool)
        link_y[r0 : r1 - 1, c0:c1] = ly
        parts = _Parts(labels, crop_labels, (r0, c0), count, hc, rgb, p.merge_step, _steep(hc, p.wall_slope))
        return _Scene(depth, valid, h, foreground, link_x, link_y, parts, T_plane_camera, ray_x, ray_y, s)

    def _fit_plane(self, depth, valid, ray_x, ray_y) -> np.ndarray:
        """T_plane_camera of the dominant plane (z up towards the camera), by RANSAC on the depth points."""
        p = self.params
        rows, cols = np.nonzero(valid)
        if rows.size < 3:
            raise PerceptionError(PerceptionReason.NO_PLANE, "frame.depth has fewer than 3 valid pixels: cannot fit a support plane")
        rng = np.random.default_rng(0)  # the same frame always gives the same plane
        pick = rng.choice(rows.size, size=min(p.ransac_samples, rows.size), replace=False)
        r, c = rows[pick], cols[pick]
        z = depth[r, c].astype(np.float64)
        pts = np.stack([ray_x[c] * z, ray_y[r] * z, z], axis=1)
        triples = rng.integers(0, len(pts), size=(p.ransac_iterations, 3))
        a, b, d = pts[triples[:, 0]], pts[triples[:, 1]], pts[triples[:, 2]]
        normals = np.cross(b - a, d - a)
        norms = np.linalg.norm(normals, axis=1)
        ok = norms > 1e-9
        if not np.any(ok):
            raise PerceptionError(PerceptionReason.NO_PLANE, "frame.depth points are collinear: cannot fit a support plane")
        normals, a = normals[ok] / norms[ok, None], a[ok]
        offsets = -np.einsum("ij,ij->i", normals, a)
        inliers = np.abs(pts @ normals.T + offsets) < p.plane_tolerance
        best = int(np.argmax(inliers.sum(axis=0)))
        sel = pts[inliers[:, best]]
        centre = sel.mean(axis=0)
        normal = np.linalg.svd(sel - centre, full_matrices=False)[2][2]
        if normal @ -centre < 0:  # the plane's z axis points towards the camera (the origin)
            normal = -normal
        x_axis = np.cross([0.0, 1.0, 0.0], normal)
        if np.linalg.norm(x_axis) < 1e-6:
            x_axis = np.cross([1.0, 0.0, 0.0], normal)
        x_axis /= np.linalg.norm(x_axis)
        y_axis = np.cross(normal, x_axis)
        R_camera_plane = np.stack([x_axis, y_axis, normal], axis=1)
        T = np.eye(4)
        T[:3, :3] = R_camera_plane.T
        T[:3, 3] = -R_camera_plane.T @ centre
        return T

    # --------------------------------------------------------------- prompts
    def _point_region(self, scene: "_Scene", prompt: PointPrompt) -> "_Region":
        s = scene.scale
        rows, cols = scene.foreground.shape
        j = min(int(prompt.u) // s, cols - 1)
        i = min(int(prompt.v) // s, rows - 1)
        seed = self._nearest_foreground(scene, i, j)
        if seed is None:
            raise PerceptionError(
                PerceptionReason.NO_OBJECT_AT_POINT,
                f"click ({prompt.u:.0f}, {prompt.v:.0f}): nothing stands above the table there; click on an object",
            )
        blobs = self._object_of(scene, int(scene.parts.labels[seed]), seed)
        region = next((b for b in blobs if b.contains(seed)), blobs[0])
        return self._with_container(scene, region)

    def _with_container(self, scene: "_Scene", region: "_Region") -> "_Region":
        """A click inside a cup, a bowl or an open box lands on its floor, a region the rim encloses: the
        object is the whole container. The region is the floor when the object that most of a thin band
        around it belongs to encloses it, stands above it and has its colour; the result is that object
        and the region together."""
        p = self.params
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
                or _chroma_distance(scene.parts, labels[inside], labels[on_wall]) > p.container_chroma):
            return region
        i, j = (int(v) for v in np.argwhere(on_wall)[0])
        blobs = self._object_of(scene, wall, (i, j))
        rim = next((b for b in blobs if b.contains((i, j))), blobs[0])
        rim_full = np.zeros(labels.shape, bool)
        rim_full[rim.rows, rim.cols] = rim.mask
        rim_full &= ~inside
        # enclosed: the region lies in a hole of the rim object's mask (closed over a pixel's gap: thin walls)
        closed = cv2.morphologyEx(rim_full.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
        outside = np.pad(closed == 0, 1, constant_values=True).astype(np.uint8)
        _, pieces = cv2.connectedComponents(outside, connectivity=4)
        hole = (pieces[1:-1, 1:-1] != pieces[0, 0]) & (closed == 0)
        enclosed = np.mean(hole[inside]) >= p.container_enclosed
        rises = np.median(scene.height[band & rim_full]) - np.median(scene.height[inside]) >= p.container_rise
        alike = _chroma_distance(scene.parts, labels[inside], labels[rim_full]) <= p.container_chroma
        if not (enclosed and rises and alike):
            return region
        whole = inside | rim_full
        rows, cols = np.nonzero(whole)
        i0, j0 = int(rows.min()), int(cols.min())
        return _Region(whole[i0: rows.max() + 1, j0: cols.max() + 1], i0, j0)

    def _nearest_foreground(self, scene: "_Scene", i: int, j: int) -> tuple[int, int] | None:
        """The object pixel nearest to (i, j) within the click radius (a click just beside an object means it)."""
        r = self.params.click_radius
        i0, j0 = max(0, i - r), max(0, j - r)
        ii, jj = np.nonzero(scene.parts.labels[i0 : i + r + 1, j0 : j + r + 1] > 0)
        if ii.size == 0:
            return None
        k = int(np.argmin(np.hypot(ii + i0 - i, jj + j0 - j)))
        return int(ii[k] + i0), int(jj[k] + j0)

    def _object_of(
        self, scene: "_Scene", label: int, seed: tuple[int, int], box_parts: np.ndarray | None = None
    ) -> list["_Region"]:
        """The object that part ``label`` belongs to: its parts merged, pieces split off by things
        standing on it joined, side walls taken back; several when objects of one colour touch over a neck.
        With ``box_parts`` (a flag per part: mostly inside the prompt box), parts of the object's colour and
        height in the box join without touching it; without (a click), a neighbour of the object's colour
        lying a pixel or two away is left out."""
        p = self.params
        parts = scene.parts
        growth = _Growth(parts, label)
        self._merge_parts(parts, growth, [label])
        if box_parts is not None:
            mates = np.flatnonzero(box_parts & self._like_parts(parts, growth, p.merge_drop, p.merge_rise))
            for b in mates:
                growth.add(int(b))
            self._merge_parts(parts, growth, [int(b) for b in mates])
        rows, cols = parts.labels.shape
        for _ in range(p.occluder_rounds):
            whole = parts.paint(growth.member)
            j, i, w, h = parts.bounding_rect(whole)
            r = p.occluder_reach
            i0, j0, i1, j1 = max(0, i - r), max(0, j - r), min(rows, i + h + r), min(cols, j + w + r)
            found = self._pieces_behind_occluders(scene, growth, whole[i0:i1, j0:j1], (i0, i1, j0, j1), seed)
            if not found:
                break
            for b in found:
                growth.add(b)
            self._merge_parts(parts, growth, found)
        whole = parts.paint(growth.member)
        j, i, w, h = parts.bounding_rect(whole)
        r = p.wall_reach
        i0, j0, i1, j1 = max(0, i - r), max(0, j - r), min(rows, i + h + r), min(cols, j + w + r)
        region = _Region(whole[i0:i1, j0:j1].astype(bool), i0, j0)
        if box_parts is None:
            region = self._without_gap_neighbours(scene, region, seed)
        return [self._take_walls(scene, blob) for blob in self._split_at_necks(region)]

    def _split_at_necks(self, region: "_Region") -> list["_Region"]:
        """Objects of one colour that touch over a narrow neck (two boxes corner to corner) come apart:
        the blobs that survive an opening wider than the neck, each with the pixels nearest to it.
        Thin parts (legs, tails, a tape's ring) vanish in the opening and stay with their nearest blob."""
        p = self.params
        mask = region.mask.astype(np.uint8)
        opened = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self._neck_kernel)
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
            blobs.append(_Region(region.mask & (nearest == nearest[i, j]), region.i0, region.j0))
        return blobs

    def _without_gap_neighbours(self, scene: "_Scene", region: "_Region", seed: tuple[int, int]) -> "_Region":
        """The clicked object without a neighbour of its colour that lies a pixel or two away.

        The gap rule joins an object's own pieces across a crease or a thin dip; it joins just as well a
        second object of the same colour lying beside the first (two bananas, two bottles of a cluttered
        scene), and the grasp may then go to the neighbour. An object-sized piece of the mask whose
        separation from the clicked piece is table, not something standing higher, is such a neighbour,
        and so are the object-sized pieces beside it; pieces apart across an occluder stay. Only for a
        click: a box prompt's box already bounds its object. Two pieces that close round a patch of table
        are one ring (a tape seen from above, broken at two thin places), not two objects.
        """
        p = self.params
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
        grown = {k: cv2.dilate((pieces == k).astype(np.uint8), self._gap_kernel).astype(bool) for k in big}
        bridged_pieces: dict[int, tuple[np.ndarray, int]] = {}

        def bridged(k: int) -> tuple[np.ndarray, int]:
            # A ring breaks wider at its thin sides than the gap that joined it: bridge twice the gap. Only
            # needed for pieces across table from another, so made on first use.
            if k not in bridged_pieces:
                piece = cv2.dilate(grown[k].astype(np.uint8), self._gap_kernel).astype(bool)
                bridged_pieces[k] = piece, _enclosed_area(piece)
            return bridged_pieces[k]

        def across_table(a: int, b: int) -> bool:
            between = grown[a] & grown[b] & (mask == 0)
            if not np.any(between) or float(np.mean(height[between] > top + p.occluder_height)) >= 0.5:
                return False
            # Only table that the two close round together counts: a whole ring (a second tape) has its own.
            (piece_a, holes_a), (piece_b, holes_b) = bridged(a), bridged(b)
            closed = _enclosed_area(piece_a | piece_b) - holes_a - holes_b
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
        return _Region(region.mask & ~np.isin(owner, neighbours), region.i0, region.j0)

    def _pieces_behind_occluders(
        self, scene: "_Scene", growth: "_Growth", inner: np.ndarray, window, seed
    ) -> list[int]:
        """Parts of the object's colour at its height that the object reaches only across pixels standing
        higher than it (other objects lying on it) or across a gap of a pixel or two."""
        p = self.params
        parts = scene.parts
        i0, i1, j0, j1 = window
        like = self._like_parts(parts, growth, p.occluder_height, p.occluder_height)
        if not np.any(like):
            return []
        labels = parts.labels[i0:i1, j0:j1]
        candidate = like[labels]
        if not np.any(candidate):
            return []
        higher = scene.height[i0:i1, j0:j1] > growth.ref + p.occluder_height
        # Crossing a gap of a pixel or two (a thin object dipping under the foreground height, a crease).
        near = cv2.dilate(inner.astype(np.uint8), self._gap_kernel).astype(bool)
        passable = (near | higher | candidate).astype(np.uint8)
        fill = np.zeros((passable.shape[0] + 2, passable.shape[1] + 2), np.uint8)
        cv2.floodFill(passable, fill, (seed[1] - j0, seed[0] - i0), 1, 0, 0, 4 | cv2.FLOODFILL_MASK_ONLY | (1 << 8))
        reached = fill[1:-1, 1:-1].astype(bool) & candidate
        return [int(b) for b in np.unique(labels[reached])]

    def _like_parts(self, parts: "_Parts", growth: "_Growth", below: float, above: float) -> np.ndarray:
        """Flag per part: not yet merged, of the object's colour, its mean height within [ref - below, ref + above]."""
        p = self.params
        chroma = growth.rgb_sum / growth.rgb_sum.sum()
        brightness = growth.rgb_sum.sum() / growth.area
        like = (
            (np.abs(parts.chroma - chroma).sum(axis=1) <= p.merge_chroma)
            & (parts.brightness >= brightness / p.merge_brightness)
            & (parts.brightness <= brightness * p.merge_brightness)
            & (parts.mean_h >= growth.ref - below)
            & (parts.mean_h <= growth.ref + above)
            & (parts.area >= 3)
            & (growth.member == 0)
        )
        like[0] = False
        return like

    def _merge_parts(self, parts: "_Parts", growth: "_Growth", frontier: list[int]) -> None:
        """Grow over neighbouring parts of the same object.

        A neighbour joins when its colour matches in chromaticity (shading changes brightness, not
        chromaticity), the boundary between them is partly depth-continuous, and it neither stands
        well above the seed part (an object on top) nor, being a large flat surface, lies well below
        it (the object underneath); small steep parts reached by climbing are the walls of something
        standing on the object and stay out.
        """
        p = self.params
        frontier = list(frontier)
        while frontier:
            a = frontier.pop()
            for b, (_, rise, continuity) in parts.neighbours(a).items():
                if growth.member[b] or continuity <= 0.25 or not self._joins(parts, growth, b):
                    continue
                if parts.mean_h[b] > growth.ref + p.merge_rise and (
                    continuity < p.rise_continuity
                    or parts.steep[a] > p.wall_fraction
                    or parts.area[b] > p.rise_max_area
                ):
                    continue  # well above the object behind a depth step or up a wall: something standing on it
                if rise > p.edge_height and (parts.area[b] < p.merge_flat_area or parts.steep[b] > p.wall_fraction):
                    continue  # climbing a wall (or a speck): the side of something standing on the object
                growth.add(b)
                frontier.append(b)

    def _joins(self, parts: "_Parts", growth: "_Growth", b: int) -> bool:
        p = self.params
        if parts.brightness[b] <= 0:
            return False
        chroma = growth.rgb_sum / growth.rgb_sum.sum()
        if np.abs(chroma - parts.chroma[b]).sum() > p.merge_chroma * (2.0 if parts.area[b] <= 2 else 1.0):
            return False
        ratio = parts.brightness[b] / (growth.rgb_sum.sum() / growth.area)
        if not (1.0 / p.merge_brightness <= ratio <= p.merge_brightness):
            return False
        h = parts.mean_h[b]
        return not (parts.area[b] >= p.merge_flat_area and h < growth.ref - p.merge_drop)

    def _box_region(self, scene: "_Scene", prompt: BoxPrompt) -> "_Region":
        candidates = self._box_candidates(scene, prompt)
        if not candidates:
            raise PerceptionError(
                PerceptionReason.NO_OBJECT_IN_BOX,
                f"box ({prompt.u0:.0f}, {prompt.v0:.0f}, {prompt.u1:.0f}, {prompt.v1:.0f}): no object fits inside it",
            )
        in_box = [c for c in candidates if c.in_box]
        if prompt.votes is not None and in_box:
            votes = np.asarray(prompt.votes, dtype=np.float64)
            return max(in_box, key=lambda c: (self._vote(scene, c.region, votes), c.fit)).region
        return max(candidates, key=lambda c: (c.in_box, c.fit)).region

    def _vote(self, scene: "_Scene", region: "_Region", votes: np.ndarray) -> float:
        """Mean probability of the votes on the region's pixels, with ``box_vote_prior`` votes of 0 added."""
        s = scene.scale
        i = np.rint(votes[:, 1] / s).astype(int) - region.i0
        j = np.rint(votes[:, 0] / s).astype(int) - region.j0
        rows, cols = region.mask.shape
        within = (i >= 0) & (i < rows) & (j >= 0) & (j < cols)
        on = np.zeros(len(votes), bool)
        on[within] = region.mask[i[within], j[within]]
        return float(votes[on, 2].sum() / (np.count_nonzero(on) + self.params.box_vote_prior))

    def _box_candidates(self, scene: "_Scene", prompt: BoxPrompt) -> list["_BoxCandidate"]:
        """The objects of the parts with most pixels in the box, clipped to its margin, each with its fit."""
        p = self.params
        box = self._working_box(scene, prompt)
        rows, cols = scene.foreground.shape
        j0, i0 = max(0, int(np.floor(box[0]))), max(0, int(np.floor(box[1])))
        j1, i1 = min(cols, max(int(np.ceil(box[2])), j0 + 1)), min(rows, max(int(np.ceil(box[3])), i0 + 1))
        inside = scene.parts.labels[i0:i1, j0:j1]
        in_box = np.bincount(inside.ravel(), minlength=scene.parts.count)
        in_box[0] = 0
        if not np.any(in_box):
            raise PerceptionError(
                PerceptionReason.NO_OBJECT_IN_BOX,
                f"box ({prompt.u0:.0f}, {prompt.v0:.0f}, {prompt.u1:.0f}, {prompt.v1:.0f}): "
                "nothing stands above the table inside it",
            )
        mu, mv = p.box_margin * (box[2] - box[0]), p.box_margin * (box[3] - box[1])
        window = (int(box[1] - mv), int(np.ceil(box[3] + mv)), int(box[0] - mu), int(np.ceil(box[2] + mu)))
        r0, r1, c0, c1 = max(0, window[0]), min(rows, window[1]), max(0, window[2]), min(cols, window[3])
        in_window = np.bincount(scene.parts.labels[r0:r1, c0:c1].ravel(), minlength=scene.parts.count)
        box_parts = in_window >= p.box_part_inside * np.maximum(scene.parts.area, 1)
        box_parts[0] = False
        candidates = []
        covered = np.zeros(scene.parts.count, bool)
        tried = 0
        for label in np.argsort(in_box)[::-1]:
            if tried == p.box_candidates or in_box[label] < 3:
                break
            if covered[label]:
                continue
            tried += 1
            ii, jj = np.nonzero(inside == label)
            for region in self._object_of(scene, int(label), (int(ii[0] + i0), int(jj[0] + j0)), box_parts):
                # Parts this object holds need no candidate of their own; a few pixels of a neighbour's
                # part (a wall taken back, a hole filled) do not make the neighbour's part covered.
                held = np.bincount(scene.parts.labels[region.rows, region.cols][region.mask], minlength=scene.parts.count)
                covered |= held >= 0.5 * scene.parts.area
                total = np.count_nonzero(region.mask)
                fit = _box_iou(region.bbox(), box)  # unclipped: an object reaching far out of the box does not fit it
                region = region.clipped(*window)
                if region is None:
                    continue
                # A box holds all of its object's visible pixels: an object reaching out of it (beyond the
                # margin) is something else, e.g. a long object lying on the boxed one.
                within = fit >= p.box_min_fit and np.count_nonzero(region.mask) >= (1.0 - p.box_outside) * total
                candidates.append(_BoxCandidate(region, fit, bool(within)))
        return candidates

    def _working_box(self, scene: "_Scene", prompt: BoxPrompt) -> tuple[float, float, float, float]:
        """The box in working pixels, clipped to the image (a box may reach past the image edge)."""
        s = scene.scale
        rows, cols = scene.foreground.shape
        u0, v0 = max(0.0, prompt.u0 / s), max(0.0, prompt.v0 / s)
        return (u0, v0, min(float(cols), prompt.u1 / s), min(float(rows), prompt.v1 / s))

    # ------------------------------------------------------------ clean up
    def _take_walls(self, scene: "_Scene", region: "_Region") -> "_Region":
        """Add the foreground pixels next to the region that lie under its footprint on the plane and
        not above its top: the object's visible side walls, cut from the top by the depth-continuity test."""
        p = self.params
        rows, cols = region.rows, region.cols
        h = scene.height[rows, cols]
        depth = scene.depth[rows, cols]
        x = _plane_coordinate(scene.T_plane_camera, 0, depth, scene.ray_x[cols], scene.ray_y[rows])
        y = _plane_coordinate(scene.T_plane_camera, 1, depth, scene.ray_x[cols], scene.ray_y[rows])
        inner = region.mask
        top = float(np.max(h[inner])) + p.wall_height_tolerance

        cell = p.footprint_margin
        ox, oy = float(np.min(x[inner])) - 2 * cell, float(np.min(y[inner])) - 2 * cell
        gx = np.round((x[inner] - ox) / cell).astype(np.int32)
        gy = np.round((y[inner] - oy) / cell).astype(np.int32)
        grid = np.zeros((int(gy.max()) + 3, int(gx.max()) + 3), np.uint8)
        cv2.fillConvexPoly(grid, cv2.convexHull(np.stack([gx, gy], axis=1)), 1)
        grid = cv2.dilate(grid, np.ones((3, 3), np.uint8))  # the hull of pixel centres falls short of the edge

        candidates = scene.foreground[rows, cols] & ~inner & (h <= top) & _steep(h, p.wall_slope)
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
        return _Region(fill[1:-1, 1:-1].astype(bool) | inner, region.i0, region.j0)

    def _fill_small_holes(self, scene: "_Scene", region: "_Region") -> "_Region":
        """Fill holes that are sensor drop-outs or a few pixels of noise; keep real ones (a tape's inside)."""
        outside = np.pad(~region.mask, 1, constant_values=True).astype(np.uint8)
        count, labels, stats, _ = cv2.connectedComponentsWithStats(outside, connectivity=4)
        if count <= 2:  # the region itself (label 0) and what surrounds it
            return region
        border = labels[0, 0]
        labels = labels[1:-1, 1:-1]
        holes = (labels > 0) & (labels != border)
        if not np.any(holes):
            return region
        no_depth = ~scene.valid[region.rows, region.cols]
        raised = scene.foreground[region.rows, region.cols]
        area = stats[:, cv2.CC_STAT_AREA]
        small = area <= self.params.max_hole_area
        all_missing = np.bincount(labels[no_depth], minlength=count) == area
        # A ring whose inside stands above the table but below the ring is one object (a cup seen from its rim);
        # one whose inside shows the table has a real hole (a tape), one whose inside is higher carries another
        # object (something standing on it).
        fill = small | all_missing
        height = scene.height[region.rows, region.cols]
        parts = scene.parts.labels[region.rows, region.cols]
        ring_height, ring_parts = np.median(height[region.mask]), parts[region.mask]
        for k in np.flatnonzero((np.bincount(labels[raised], minlength=count) >= self.params.raised_hole_fraction * area)
                                & ~fill):
            hole = labels == k
            if (k != border and k > 0 and np.median(height[hole]) <= ring_height - self.params.container_rise
                    and _chroma_distance(scene.parts, parts[hole], ring_parts) <= self.params.container_chroma):
                fill[k] = True
        return _Region(region.mask | (holes & fill[labels]), region.i0, region.j0)

    def _score(self, scene: "_Scene", region: "_Region") -> float:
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

    def _trim_to_foreground(self, scene: "_Scene", frame: RGBDFrame, mask: np.ndarray) -> np.ndarray:
        """Drop the mask's camera pixels that lie on the table: the working resolution blurs the outline
        by a camera pixel or two, which on a small object is a sizeable share of its area."""
        if self.params.scale == 1 or not np.any(mask):
            return mask
        x, y, w, h = cv2.boundingRect(mask.astype(np.uint8))
        depth = _denoised_depth(np.asarray(frame.depth[y : y + h, x : x + w], dtype=np.float32))
        ray_x, ray_y = _unit_rays(frame.K, np.arange(x, x + w), np.arange(y, y + h))
        height = _plane_coordinate(scene.T_plane_camera, 2, depth, ray_x, ray_y)
        table = height <= self.params.foreground_height  # NaN (no depth) compares False: kept
        trimmed = mask.copy()
        trimmed[y : y + h, x : x + w] &= ~table
        return trimmed

    def _to_camera_resolution(self, region: "_Region", height: int, width: int) -> np.ndarray:
        """The camera-resolution mask. Working pixel j sampled camera pixel s*j, so camera pixel x lies at
        working coordinate x / s: interpolate there (a plain repeat would shift the mask by half a block)."""
        s = self.params.scale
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


@dataclass(frozen=True)
class _BoxCandidate:
    """An object a box prompt may mean: its region (clipped to the box's margin), its box IoU, and whether
    it lies within the box (holds all its pixels within the margin, and is more than a speck)."""

    region: "_Region"
    fit: float
    in_box: bool


@dataclass
class _Region:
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

    def clipped(self, r0: int, r1: int, c0: int, c1: int) -> "_Region | None":
        """The part inside rows r0..r1, columns c0..c1 (working px), or None when nothing is left."""
        keep = np.zeros_like(self.mask)
        keep[max(0, r0 - self.i0) : max(0, r1 - self.i0), max(0, c0 - self.j0) : max(0, c1 - self.j0)] = True
        mask = self.mask & keep
        return _Region(mask, self.i0, self.j0) if np.any(mask) else None


@dataclass
class _Scene:
    """Per-frame working arrays at the reduced resolution."""

    depth: np.ndarray
    valid: np.ndarray
    height: np.ndarray
    foreground: np.ndarray
    link_x: np.ndarray
    link_y: np.ndarray
    parts: "_Parts"
    T_plane_camera: np.ndarray
    ray_x: np.ndarray
    ray_y: np.ndarray
    scale: int


class _Growth:
    """The parts merged so far into one object, with their colour sum, pixel count and reference height."""

    def __init__(self, parts: "_Parts", seed: int):
        self.parts = parts
        self.member = np.zeros(parts.count, np.uint8)
        self.member[seed] = 1
        self.rgb_sum = parts.rgb_sum[seed].copy()
        self.area = int(parts.area[seed])
        self.ref = float(parts.mean_h[seed])

    def add(self, b: int) -> None:
        self.member[b] = 1
        self.rgb_sum += self.parts.rgb_sum[b]
        self.area += int(self.parts.area[b])


def _chroma_distance(parts: "_Parts", labels_a: np.ndarray, labels_b: np.ndarray) -> float:
    """Chromaticity distance between two sets of pixels, given by the labels of the parts they lie on."""
    def chroma(labels: np.ndarray) -> np.ndarray:
        counts = np.bincount(labels[labels > 0], minlength=parts.count).astype(np.float64)
        rgb = (counts[:, None] * parts.rgb_sum / np.maximum(parts.area, 1)[:, None]).sum(axis=0)
        return rgb / max(rgb.sum(), 1e-9)

    return float(np.abs(chroma(labels_a) - chroma(labels_b)).sum())


class _Parts:
    """The graph's components ("parts": pieces of surface of one colour without depth steps) with their
    pixel count, colour sum, mean height, and the boundaries between them."""

    def __init__(self, labels: np.ndarray, crop_labels: np.ndarray, origin: tuple[int, int], count: int,
                 h: np.ndarray, rgb: np.ndarray, step: float, steep: np.ndarray):
        """``labels`` over the working image; ``crop_labels``, ``h``, ``rgb`` over the window holding all
        parts, whose top-left working pixel is ``origin`` (row, column)."""
        self.labels, self.count = labels, count
        self._crop_labels = crop_labels
        self._r0, self._c0 = origin
        labels = crop_labels
        where = np.flatnonzero(labels)
        flat = labels.ravel()[where]
        self.area = np.bincount(flat, minlength=count)
        colours = rgb.reshape(-1, 3)[where].astype(np.float64)
        self.rgb_sum = np.stack([np.bincount(flat, colours[:, c], minlength=count) for c in range(3)], axis=1)
        self.mean_h = np.bincount(flat, h.ravel()[where], minlength=count) / np.maximum(self.area, 1)
        totals = self.rgb_sum.sum(axis=1)
        self.chroma = self.rgb_sum / np.maximum(totals, 1e-9)[:, None]
        self.brightness = totals / np.maximum(self.area, 1)
        # Share of each part's pixels on steep surfaces: walls seen from above.
        self.steep = np.bincount(flat, steep.ravel()[where], minlength=count) / np.maximum(self.area, 1)
        # Boundary pixel pairs between two different parts, ordered (low label, high label).
        pairs = []
        for a, b, ha, hb in (
            (labels[:, :-1], labels[:, 1:], h[:, :-1], h[:, 1:]),
            (labels[:-1], labels[1:], h[:-1], h[1:]),
        ):
            sel = (a != b) & (a > 0) & (b > 0)
            pairs.append((a[sel], b[sel], (hb[sel] - ha[sel])))
        la = np.concatenate([q[0] for q in pairs])
        lb = np.concatenate([q[1] for q in pairs])
        dh = np.concatenate([q[2] for q in pairs])
        swap = la > lb
        lo, hi = np.where(swap, lb, la), np.where(swap, la, lb)
        rise = np.where(swap, -dh, dh)  # height of the high-label side minus the low-label side
        keys, inverse = np.unique(lo.astype(np.int64) * count + hi, return_inverse=True)
        n = np.bincount(inverse, minlength=len(keys))
        self._pair_lo, self._pair_hi = (keys // count).astype(np.int64), (keys % count).astype(np.int64)
        self._pair_count = n
        self._pair_rise = np.bincount(inverse, rise, minlength=len(keys)) / np.maximum(n, 1)
        self._pair_continuity = np.bincount(inverse, np.abs(rise) <= step, minlength=len(keys)) / np.maximum(n, 1)
        order_lo, order_hi = np.argsort(self._pair_lo, kind="stable"), np.argsort(self._pair_hi, kind="stable")
        self._by_lo, self._lo_sorted = order_lo, self._pair_lo[order_lo]
        self._by_hi, self._hi_sorted = order_hi, self._pair_hi[order_hi]
        self._cache: dict[int, dict[int, tuple[int, float, float]]] = {}

    def paint(self, flags: np.ndarray) -> np.ndarray:
        """uint8 working image: 1 where the part's flag is set (parts live in the crop, nothing outside)."""
        out = np.zeros(self.labels.shape, np.uint8)
        h, w = self._crop_labels.shape
        out[self._r0 : self._r0 + h, self._c0 : self._c0 + w] = flags[self._crop_labels]
        return out

    def bounding_rect(self, painted: np.ndarray) -> tuple[int, int, int, int]:
        """cv2.boundingRect of a painted image, looking only inside the crop."""
        h, w = self._crop_labels.shape
        j, i, bw, bh = cv2.boundingRect(painted[self._r0 : self._r0 + h, self._c0 : self._c0 + w])
        return j + self._c0, i + self._r0, bw, bh

    def neighbours(self, a: int) -> dict[int, tuple[int, float, float]]:
        """Parts bordering part ``a``: {label: (boundary pixels, mean rise of that part over a,
        continuous fraction of the boundary)}."""
        found = self._cache.get(a)
        if found is not None:
            return found
        found = {}
        for order, sorted_labels, other, sign in (
            (self._by_lo, self._lo_sorted, self._pair_hi, 1.0),
            (self._by_hi, self._hi_sorted, self._pair_lo, -1.0),
        ):
            first, last = np.searchsorted(sorted_labels, [a, a + 1])
            for k in order[first:last]:
                found[int(other[k])] = (
                    int(self._pair_count[k]), sign * float(self._pair_rise[k]), float(self._pair_continuity[k])
                )
        self._cache[a] = found
        return found


_CHANNEL_SUM = np.ones((1, 3), np.float32)


def _links(h_a, h_b, rgb_a, rgb_b, p: SegmentationParams) -> np.ndarray:
    colour = cv2.transform(cv2.absdiff(rgb_a, rgb_b), _CHANNEL_SUM)  # L1 over the channels, saturating at 255
    return (np.abs(h_a - h_b) <= p.edge_height) & (colour <= p.edge_colour)


def _steep(h: np.ndarray, slope: float) -> np.ndarray:
    """Pixels on a steep surface: the height falls (or rises) by more than ``slope`` on both sides along
    a row or a column. A flat surface next to a wall is not steep, though one of its neighbours differs."""
    out = np.zeros(h.shape, bool)
    before, after = h[:, 1:-1] - h[:, :-2], h[:, 2:] - h[:, 1:-1]
    out[:, 1:-1] |= (before * after > 0) & (np.minimum(np.abs(before), np.abs(after)) > slope)
    before, after = h[1:-1] - h[:-2], h[2:] - h[1:-1]
    out[1:-1] |= (before * after > 0) & (np.minimum(np.abs(before), np.abs(after)) > slope)
    return out


def _plane_coordinate(T_plane_camera: np.ndarray, axis: int, depth, ray_x, ray_y) -> np.ndarray:
    """One coordinate (0 x, 1 y, 2 height) in the plane frame of every pixel of ``depth``."""
    R, t = T_plane_camera[:3, :3], T_plane_camera[:3, 3]
    per_unit_depth = (
        np.float32(R[axis, 0]) * ray_x[None, :] + np.float32(R[axis, 1]) * ray_y[:, None] + np.float32(R[axis, 2])
    )
    return depth * per_unit_depth + np.float32(t[axis])


def _known_plane(T_base_camera) -> np.ndarray | None:
    """T_base_camera itself when it is a finite rigid pose with the camera above the table z = 0."""
    if T_base_camera is None:
        return None
    T = np.asarray(T_base_camera, dtype=np.float64)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        return None
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-4) or T[2, 3] <= 0:
        return None
    return T


def _check_frame(frame: RGBDFrame) -> tuple[int, int]:
    rgb, depth = np.asarray(frame.rgb), np.asarray(frame.depth)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise PerceptionError(PerceptionReason.BAD_FRAME, f"frame.rgb has shape {rgb.shape} dtype {rgb.dtype}: expected HxWx3 uint8")
    if depth.shape != rgb.shape[:2]:
        raise PerceptionError(
            PerceptionReason.BAD_FRAME, f"frame.depth has shape {depth.shape}: expected {rgb.shape[:2]} like frame.rgb"
        )
    K = np.asarray(frame.K)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise PerceptionError(PerceptionReason.BAD_FRAME, "frame.K is not a 3x3 intrinsics matrix with positive focal lengths")
    return rgb.shape[0], rgb.shape[1]


def _check_prompt(prompt, width: int, height: int) -> None:
    if isinstance(prompt, PointPrompt):
        u, v = prompt.u, prompt.v
        if not (np.isfinite(u) and np.isfinite(v) and 0 <= u < width and 0 <= v < height):
            raise PerceptionError(
                PerceptionReason.BAD_PROMPT, f"point prompt ({u}, {v}) is outside the {width}x{height} image: click inside it"
            )
        return
    if isinstance(prompt, BoxPrompt):
        corners = (prompt.u0, prompt.v0, prompt.u1, prompt.v1)
        if not all(np.isfinite(c) for c in corners):
            raise PerceptionError(PerceptionReason.BAD_PROMPT, f"box prompt {corners} has a non-finite corner")
        if prompt.u1 - prompt.u0 < 1 or prompt.v1 - prompt.v0 < 1:
            raise PerceptionError(
                PerceptionReason.BAD_PROMPT, f"box prompt {corners} is empty: give (u0, v0, u1, v1) with u1 > u0 and v1 > v0"
            )
        if prompt.u1 <= 0 or prompt.v1 <= 0 or prompt.u0 >= width or prompt.v0 >= height:
            raise PerceptionError(
                PerceptionReason.BAD_PROMPT, f"box prompt {corners} lies outside the {width}x{height} image: give a box on the image"
            )
        if prompt.votes is not None:
            votes = np.asarray(prompt.votes)
            if votes.ndim != 2 or votes.shape[1] != 3 or not np.all(np.isfinite(votes)):
                raise PerceptionError(
                    PerceptionReason.BAD_PROMPT, f"box prompt votes of shape {votes.shape}: give finite (N, 3) rows (u, v, probability)"
                )
        return
    raise PerceptionError(
        PerceptionReason.BAD_PROMPT, f"prompt of type {type(prompt).__name__}: give a PointPrompt(u, v) or BoxPrompt(u0, v0, u1, v1)"
    )


def _denoised_depth(depth: np.ndarray) -> np.ndarray:
    """float32 depth with a 3x3 median (removes sensor holes and single-pixel spikes but keeps depth
    steps sharp); pixels without a reading are NaN."""
    depth = cv2.medianBlur(np.where(np.isfinite(depth), depth, 0.0).astype(np.float32), 3)
    depth[depth <= 0] = np.nan
    return depth


def _unit_rays(K, us: np.ndarray, vs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """x / z of camera columns ``us`` and y / z of rows ``vs``: the rays at unit depth."""
    K = np.asarray(K, dtype=np.float64)
    return ((us - K[0, 2]) / K[0, 0]).astype(np.float32), ((vs - K[1, 2]) / K[1, 1]).astype(np.float32)


def _subsample(image: np.ndarray, s: int) -> np.ndarray:
    """image[::s, ::s] as a contiguous array (camera pixel (s*j, s*i) becomes working pixel (j, i))."""
    if s == 1:
        return np.ascontiguousarray(image)
    height, width = image.shape[:2]
    if height % s == 0 and width % s == 0:
        # Nearest-neighbour resizing by an exact 1/s picks the same pixels, faster than a strided copy.
        return cv2.resize(image, (width // s, height // s), interpolation=cv2.INTER_NEAREST)
    return np.ascontiguousarray(image[::s, ::s])


def _enclosed_area(mask: np.ndarray) -> int:
    """Pixels that ``mask`` surrounds: the holes its outline closes, not reachable from outside it."""
    outside = np.pad(~mask, 1, constant_values=True).astype(np.uint8)
    fill = np.zeros((outside.shape[0] + 2, outside.shape[1] + 2), np.uint8)
    cv2.floodFill(outside, fill, (0, 0), 1, 0, 0, 4 | cv2.FLOODFILL_MASK_ONLY | (1 << 8))
    return int(np.count_nonzero(outside[1:-1, 1:-1]) - np.count_nonzero(fill[2:-2, 2:-2]))


def _window(array: np.ndarray, rows: slice, cols: slice) -> np.ndarray:
    """array[rows, cols] where the slices may reach one past any edge; outside reads as False."""
    out = np.zeros((rows.stop - rows.start, cols.stop - cols.start), array.dtype)
    r0, c0 = max(rows.start, 0), max(cols.start, 0)
    r1, c1 = min(rows.stop, array.shape[0]), min(cols.stop, array.shape[1])
    if r1 > r0 and c1 > c0:
        out[r0 - rows.start : r1 - rows.start, c0 - cols.start : c1 - cols.start] = array[r0:r1, c0:c1]
    return out


def _box_iou(a, b) -> float:
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


_default_segmenter: Segmenter | None = None


def segment(frame: RGBDFrame, prompt: PointPrompt | BoxPrompt) -> TargetMask:
    """The mask of the object the prompt designates, with default parameters (see Segmenter.segment)."""
    global _default_segmenter
    if _default_segmenter is None:
        _default_segmenter = Segmenter()
    return _default_segmenter.segment(frame, prompt)

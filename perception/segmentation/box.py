"""The box prompt: a box designates the object it was drawn round.

A detector's box is loose: it may hold the object another lies on, or a piece of a neighbour. So the
box is matched against objects, not pixels: the parts with most pixels in the box are grown into
their objects (parts of the same colour and height inside the box join, so an object cut in two by
something lying on it is whole), each is clipped to the box's margin and rated by how well its
extent fits the box and whether it lies within it. With a detector's votes, of the objects within
the box the one they favour is taken; without, the best fit.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from perception.errors import PerceptionError, PerceptionReason
from perception.segmentation.growth import object_of
from perception.segmentation.inputs import BoxPrompt, SegmentationParams
from perception.segmentation.region import Region
from perception.segmentation.scene import Scene


@dataclass(frozen=True)
class BoxCandidate:
    """An object a box prompt may mean: its region (clipped to the box's margin), its box IoU, and whether
    it lies within the box (holds all its pixels within the margin, and is more than a speck)."""

    region: Region
    fit: float
    in_box: bool


def box_region(scene: Scene, prompt: BoxPrompt, params: SegmentationParams) -> Region:
    """Of the objects the box may mean, the one the votes favour among those that lie within it, or else
    the one that fits it best (those within it first)."""
    candidates = box_candidates(scene, prompt, params)
    if not candidates:
        raise PerceptionError(
            PerceptionReason.NO_OBJECT_IN_BOX,
            f"box ({prompt.u0:.0f}, {prompt.v0:.0f}, {prompt.u1:.0f}, {prompt.v1:.0f}): no object fits inside it",
        )
    in_box = [c for c in candidates if c.in_box]
    if prompt.votes is not None and in_box:
        votes = np.asarray(prompt.votes, dtype=np.float64)
        return max(in_box, key=lambda c: (vote(scene, c.region, votes, params.box_vote_prior), c.fit)).region
    return max(candidates, key=lambda c: (c.in_box, c.fit)).region


def box_candidates(scene: Scene, prompt: BoxPrompt, params: SegmentationParams) -> list[BoxCandidate]:
    """The objects of the parts with most pixels in the box, clipped to its margin, each with its fit."""
    p = params
    box = working_box(scene, prompt)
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
        for region in object_of(scene, int(label), (int(ii[0] + i0), int(jj[0] + j0)), p, box_parts):
            # Parts this object holds need no candidate of their own; a few pixels of a neighbour's
            # part (a wall taken back, a hole filled) do not make the neighbour's part covered.
            held = np.bincount(scene.parts.labels[region.rows, region.cols][region.mask], minlength=scene.parts.count)
            covered |= held >= 0.5 * scene.parts.area
            total = np.count_nonzero(region.mask)
            fit = box_iou(region.bbox(), box)  # unclipped: an object reaching far out of the box does not fit it
            region = region.clipped(*window)
            if region is None:
                continue
            # A box holds all of its object's visible pixels: an object reaching out of it (beyond the
            # margin) is something else, e.g. a long object lying on the boxed one.
            within = fit >= p.box_min_fit and np.count_nonzero(region.mask) >= (1.0 - p.box_outside) * total
            candidates.append(BoxCandidate(region, fit, bool(within)))
    return candidates


def vote(scene: Scene, region: Region, votes: np.ndarray, prior: float) -> float:
    """Mean probability of the votes on the region's pixels, with ``prior`` votes of 0 added."""
    s = scene.scale
    i = np.rint(votes[:, 1] / s).astype(int) - region.i0
    j = np.rint(votes[:, 0] / s).astype(int) - region.j0
    rows, cols = region.mask.shape
    within = (i >= 0) & (i < rows) & (j >= 0) & (j < cols)
    on = np.zeros(len(votes), bool)
    on[within] = region.mask[i[within], j[within]]
    return float(votes[on, 2].sum() / (np.count_nonzero(on) + prior))


def working_box(scene: Scene, prompt: BoxPrompt) -> tuple[float, float, float, float]:
    """The box in working pixels, clipped to the image (a box may reach past the image edge)."""
    s = scene.scale
    rows, cols = scene.foreground.shape
    u0, v0 = max(0.0, prompt.u0 / s), max(0.0, prompt.v0 / s)
    return (u0, v0, min(float(cols), prompt.u1 / s), min(float(rows), prompt.v1 / s))


def box_iou(a, b) -> float:
    """Intersection over union of two boxes (u0, v0, u1, v1)."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)

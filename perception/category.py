"""Category mode's target: the detector's box where the object's shape agrees, else the object of that shape.

The detector (``perception.detector``) finds the ten categories fast, but by their colours: in the plain
world it finds 96 % of them, under random colours 4 % (docs/results.md). The shape classifier
(``perception.shape``) reads no colour. ``find_target`` asks the detector first and segments its box; the
mask is taken when the classifier gives the named category at least ``CONFIRM_PROBABILITY``. Otherwise
(no box, or a box on something of another shape: a yellow box is not a banana) every object in view is
segmented (``Segmenter.objects``) and classified, and the target is, of the objects whose likeliest class
is the category with at least ``MIN_PROBABILITY``, the likeliest; with none, the category is not in view.
An object cut in two by another lying across it (a crocodile over a turtle) reads as two shapes of
nothing: every two masks that touch are asked about as one as well, and so is every chain of three or more
masks touching one another (a striped ring the segmenter cut at its stripes); such a union is taken only
when the classifier is sure of it (``MIN_PAIR_PROBABILITY``). Two objects side by side in one mask (a mango against a
dinosaur) read as neither: a mask with a neck is also asked about as the pieces the neck divides
(``neck_pieces``), each taken at ``MIN_PIECE_PROBABILITY``.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Callable

import cv2
import numpy as np

from hardware.types import RGBDFrame
from perception.detector import Detection, check_category
from perception.errors import PerceptionError, PerceptionReason
from perception.pixels import bounding_box
from perception.segmentation import BoxPrompt
from perception.shape import CLASSES, ShapeClassifier
from perception.types import TargetMask

# Tuned on eval_category_search's scenes of seeds 6000-6029, both worlds (docs/results.md, "Category mode by
# shape"). Low, because a detector's box on a shape the classifier finds merely possible is right in the plain
# world; a box on something the classifier is sure is another shape is the randomised world's usual mistake.
CONFIRM_PROBABILITY = 0.1
MIN_PROBABILITY = 0.3
# Also tuned there (0.8-0.9 alike): a pair of pieces classified at 0.9 found 4 more of 457 targets, for 2 more
# false boxes in 1,343 absent categories; lower, the unions of two objects start to pass.
MIN_PAIR_PROBABILITY = 0.9
PAIR_GAP_PX = 2  # the segmenter's cut between two pieces of one object is a pixel or two wide
# Tuned there as well: pieces of at least a fifth of their mask (0.15-0.3 alike) taken at 0.6 (0.6-0.8 alike,
# 0.5 let two more false boxes pass) found 2 more targets under random colours for no false box.
MIN_PIECE_PROBABILITY = 0.6
MIN_PIECE_SHARE = 0.2
MIN_NECK_CORE_PX = 15  # an eroded mask's part this large is a lobe, a smaller one a limb's tip
MIN_SPLIT_AREA_PX = 300  # two objects of at least 150 visible pixels each


@dataclass(frozen=True)
class CategoryTarget:
    """The mask of the named object, the detection that names it (the detector's, or the mask's box with the
    classifier's probability) and what found it: "detector", "shape", or "followed" (a retry's search for the
    object seen before, ``executive.behaviours.select_target``)."""

    mask: TargetMask
    detection: Detection
    found_by: str


def mask_box(mask: np.ndarray) -> tuple[float, float, float, float]:
    """(u0, v0, u1, v1) of a non-empty mask, the detector's box convention."""
    u, v, width, height = bounding_box(mask)
    return float(u), float(v), float(u + width), float(v + height)


def touching_pairs(masks: list[np.ndarray], gap_px: int = PAIR_GAP_PX) -> list[tuple[int, int]]:
    """Index pairs (a < b) of the masks with pixels at most ``gap_px`` apart (in rows and in columns)."""
    boxes = [bounding_box(m) for m in masks]
    kernel = np.ones((2 * gap_px + 1,) * 2, np.uint8)
    pairs = []
    for a, b in itertools.combinations(range(len(masks)), 2):
        (ua, va, wa, ha), (ub, vb, wb, hb) = boxes[a], boxes[b]
        if ua > ub + wb + gap_px or ub > ua + wa + gap_px or va > vb + hb + gap_px or vb > va + ha + gap_px:
            continue
        u0, v0 = max(min(ua, ub) - gap_px, 0), max(min(va, vb) - gap_px, 0)
        u1, v1 = max(ua + wa, ub + wb) + gap_px, max(va + ha, vb + hb) + gap_px
        near = cv2.dilate(np.asarray(masks[a][v0:v1, u0:u1], dtype=np.uint8), kernel) > 0
        if (near & masks[b][v0:v1, u0:u1]).any():
            pairs.append((a, b))
    return pairs


def touching_groups(count: int, pairs: list[tuple[int, int]]) -> list[list[int]]:
    """The masks that touch one another in chains (connected through ``pairs``), as sorted index lists, for the
    groups of three or more: a ring whose stripes the segmenter cut into pieces."""
    group_of = list(range(count))

    def root(i: int) -> int:
        while group_of[i] != i:
            group_of[i] = group_of[group_of[i]]
            i = group_of[i]
        return i

    for a, b in pairs:
        group_of[root(a)] = root(b)
    groups: dict[int, list[int]] = {}
    for i in range(count):
        groups.setdefault(root(i), []).append(i)
    return [members for members in groups.values() if len(members) >= 3]


def neck_pieces(mask: np.ndarray) -> list[np.ndarray]:
    """The pieces a neck divides ``mask`` into, two or more, each at least ``MIN_PIECE_SHARE`` of it; else [].

    The mask is eroded, a pixel of distance from its edge at a time, until its core falls apart into two or
    more lobes of ``MIN_NECK_CORE_PX``; every pixel of the mask goes to the nearest lobe.
    """
    area = np.count_nonzero(mask)
    if area < MIN_SPLIT_AREA_PX:
        return []
    u, v, width, height = bounding_box(mask)
    window = np.pad(np.asarray(mask[v:v + height, u:u + width], dtype=np.uint8), 1)
    inside = cv2.distanceTransform(window, cv2.DIST_L2, 5)
    for radius in np.arange(2.0, float(inside.max())):
        count, cores, stats, _ = cv2.connectedComponentsWithStats((inside > radius).astype(np.uint8), connectivity=8)
        lobes = [k for k in range(1, count) if stats[k, cv2.CC_STAT_AREA] >= MIN_NECK_CORE_PX]
        if len(lobes) < 2:
            continue
        seeds = np.isin(cores, lobes)
        # Each pixel labelled with its nearest seed pixel, whose core names the lobe.
        _, nearest = cv2.distanceTransformWithLabels((~seeds).astype(np.uint8), cv2.DIST_L2, 5,
                                                     labelType=cv2.DIST_LABEL_PIXEL)
        lobe_of = np.zeros(int(nearest.max()) + 1, np.int32)
        lobe_of[nearest[seeds]] = cores[seeds]
        owner = np.where(window > 0, lobe_of[nearest], 0)[1:-1, 1:-1]
        pieces = []
        for k in lobes:
            piece = np.zeros_like(mask, dtype=bool)
            piece[v:v + height, u:u + width] = owner == k
            if np.count_nonzero(piece) >= MIN_PIECE_SHARE * area:
                pieces.append(piece)
        return pieces if len(pieces) >= 2 else []
    return []


def find_target(frame: RGBDFrame, category: str, detector, segment: Callable, objects: Callable,
                shapes: ShapeClassifier | None) -> CategoryTarget:
    """The target of ``grasp <category>``: ``detector.find`` and ``segment(frame, BoxPrompt)``, checked and, where
    they fail, replaced by the shapes of ``objects(frame)`` (``Segmenter.objects``). Without ``shapes`` the
    detector's box alone decides.

    Raises PerceptionError ``unknown_category``, ``target_not_found``, or what the segmenter raises.
    """
    name = check_category(category)
    try:
        found = detector.find(frame, name)
        mask = segment(frame, BoxPrompt(*found.box, votes=found.votes))
    except PerceptionError as exc:
        if shapes is None or exc.reason not in (PerceptionReason.TARGET_NOT_FOUND, PerceptionReason.NO_OBJECT_IN_BOX):
            raise
        refused = str(exc)
    else:
        if shapes is None:
            return CategoryTarget(mask, found, "detector")
        # One view, not the flips' mean: every category frame pays for this check, and on the tuning seeds
        # the flips changed none of its verdicts at this threshold.
        p = float(shapes.probabilities(frame, [mask.mask], flips=False)[0, CLASSES.index(name)])
        if p >= CONFIRM_PROBABILITY:
            return CategoryTarget(mask, found, "detector")
        refused = f"the detector's {name} box holds something of another shape (p = {p:.2f})"
    masks = objects(frame)
    touching = touching_pairs([m.mask for m in masks])
    # Pairs and longer chains of touching masks, each asked about as one object.
    unions = [TargetMask(np.logical_or.reduce([masks[i].mask for i in group]), min(masks[i].score for i in group),
                         masks[group[0]].prompt)
              for group in [list(pair) for pair in touching] + touching_groups(len(masks), touching)]
    pieces = [TargetMask(piece, m.score, m.prompt) for m in masks for piece in neck_pieces(m.mask)]
    candidates = masks + unions + pieces
    if candidates:
        probabilities = shapes.probabilities(frame, [m.mask for m in candidates])
        column = CLASSES.index(name)
        needed = np.r_[np.full(len(masks), MIN_PROBABILITY), np.full(len(unions), MIN_PAIR_PROBABILITY),
                       np.full(len(pieces), MIN_PIECE_PROBABILITY)]
        p = np.where(probabilities.argmax(axis=1) == column, probabilities[:, column], 0.0)
        p = np.where(p >= needed, p, 0.0)
        best = int(np.argmax(p))
        if p[best] > 0.0:
            target = candidates[best]
            return CategoryTarget(target, Detection(mask_box(target.mask), name, float(p[best])), "shape")
    raise PerceptionError(PerceptionReason.TARGET_NOT_FOUND,
                          f"no {name} in view: {refused}, and none of the {len(masks)} objects seen has a {name}'s shape")

"""Category mode's target: the detector's box where the object's shape agrees, else the object of that shape.

The detector (``perception.detector``) finds the ten categories fast, but by their colours: in the plain
world it finds 96 % of them, under random colours 4 % (docs/results.md). The shape classifier
(``perception.shape``) reads no colour. ``find_target`` asks the detector first and segments its box; the
mask is taken when the classifier gives the named category at least ``CONFIRM_PROBABILITY``. Otherwise
(no box, or a box on something of another shape: a yellow box is not a banana) every object in view is
segmented (``Segmenter.objects``) and classified, and the target is, of the objects whose likeliest class
is the category with at least ``MIN_PROBABILITY``, the likeliest; with none, the category is not in view.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from hardware.types import RGBDFrame
from perception.detector import Detection, check_category
from perception.errors import PerceptionError, PerceptionReason
from perception.segmentation import BoxPrompt
from perception.shape import CLASSES, ShapeClassifier
from perception.types import TargetMask

# Tuned on eval_category_search's scenes of seeds 6000-6029, both worlds (docs/results.md, "Category mode by
# shape"). Low, because a detector's box on a shape the classifier finds merely possible is right in the plain
# world; a box on something the classifier is sure is another shape is the randomised world's usual mistake.
CONFIRM_PROBABILITY = 0.1
MIN_PROBABILITY = 0.3


@dataclass(frozen=True)
class CategoryTarget:
    """The mask of the named object, the detection that names it (the detector's, or the mask's box with the
    classifier's probability) and which of the two found it: "detector" or "shape"."""

    mask: TargetMask
    detection: Detection
    found_by: str


def mask_box(mask: np.ndarray) -> tuple[float, float, float, float]:
    vs, us = np.nonzero(mask)
    return float(us.min()), float(vs.min()), float(us.max() + 1), float(vs.max() + 1)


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
    if masks:
        probabilities = shapes.probabilities(frame, [m.mask for m in masks])
        column = CLASSES.index(name)
        p = np.where(probabilities.argmax(axis=1) == column, probabilities[:, column], 0.0)
        best = int(np.argmax(p))
        if p[best] >= MIN_PROBABILITY:
            target = masks[best]
            return CategoryTarget(target, Detection(mask_box(target.mask), name, float(p[best])), "shape")
    raise PerceptionError(PerceptionReason.TARGET_NOT_FOUND,
                          f"no {name} in view: {refused}, and none of the {len(masks)} objects seen has a {name}'s shape")

"""Category mode's target (perception.category.find_target) on rendered scenes, with the shipped weights."""
from __future__ import annotations

import numpy as np
import pytest

from perception.category import find_target
from perception.detector import CATEGORIES, Detection, Detector
from perception.errors import PerceptionError
from perception.segmentation import segment, segment_objects
from perception.shape import ShapeClassifier

sim = pytest.importorskip("hardware.sim")
from hardware.sim.randomised import world_scene  # noqa: E402


@pytest.fixture(scope="module")
def detector():
    return Detector.load()


@pytest.fixture(scope="module")
def shapes():
    return ShapeClassifier.load()


def render(world: str, scene: str, seed: int, category: str):
    spec, variation = world_scene(world, scene, seed, category=category)
    with sim.SimWorkcell(scene=spec, seed=seed, variation=variation) as cell:
        frame, ids = cell.robot.camera.capture(), cell.segmentation()
        objects = [(o.id, o.category) for o in cell.objects if np.count_nonzero(ids == o.id) >= 300]
    return frame, ids, objects


def iou(a, b) -> float:
    return np.count_nonzero(a & b) / np.count_nonzero(a | b)


class BoxOn:
    """A detector double that boxes one given object, whatever it is asked for (a detector fooled by colour)."""

    def __init__(self, ids: np.ndarray, object_id: int):
        vs, us = np.nonzero(ids == object_id)
        self.box = (float(us.min()), float(vs.min()), float(us.max() + 1), float(vs.max() + 1))

    def find(self, frame, category):
        return Detection(self.box, category, 0.9)


@pytest.fixture(scope="module")
def banana_beside_others():
    frame, ids, objects = render("randomised", "cluttered", 7101, "banana")
    others = [k for k, c in objects if c not in ("banana", "shape")]
    assert others and any(c == "banana" for _, c in objects)
    return frame, ids, objects, others[0]


def test_a_box_on_something_of_another_shape_is_refused_and_the_banana_found_by_shape(banana_beside_others, shapes):
    frame, ids, objects, other = banana_beside_others
    target = find_target(frame, "banana", BoxOn(ids, other), segment, segment_objects, shapes)
    assert target.found_by == "shape" and target.detection.category == "banana"
    assert max(iou(target.mask.mask, ids == k) for k, c in objects if c == "banana") >= 0.7


def test_without_the_shape_classifier_the_detectors_box_decides(banana_beside_others):
    frame, ids, objects, other = banana_beside_others
    target = find_target(frame, "banana", BoxOn(ids, other), segment, segment_objects, None)
    assert target.found_by == "detector" and iou(target.mask.mask, ids == other) >= 0.7


def test_under_random_colours_the_category_is_found_and_nothing_else_taken(detector, shapes):
    # The shipped detector finds 4 % of such targets (docs/results.md); with the shape search about nine in
    # ten of them on held-out seeds (a tape's ring cut in two is the usual miss). On these ten scenes a
    # returned mask is never another object.
    found = 0
    for k, category in enumerate(CATEGORIES):
        frame, ids, objects = render("randomised", "cluttered", 7102 + k, category)
        try:
            target = find_target(frame, category, detector, segment, segment_objects, shapes)
        except PerceptionError as exc:
            assert exc.reason == "target_not_found"
            continue
        assert max(iou(target.mask.mask, ids == k) for k, c in objects if c == category) >= 0.7, category
        found += 1
    assert found >= 8


def test_in_the_plain_world_the_detectors_box_is_confirmed(detector, shapes):
    frame, ids, objects = render("plain", "cluttered", 7115, "lemon")
    target = find_target(frame, "lemon", detector, segment, segment_objects, shapes)
    assert target.found_by == "detector"
    assert max(iou(target.mask.mask, ids == k) for k, c in objects if c == "lemon") >= 0.7


def test_an_absent_or_unknown_category_is_refused_in_one_line(detector, shapes):
    frame, ids, objects = render("randomised", "single", 7116, "box")
    present = {c for _, c in objects}
    absent = next(c for c in ("crocodile", "horse", "turtle") if c not in present)
    with pytest.raises(PerceptionError) as not_found:
        find_target(frame, absent, detector, segment, segment_objects, shapes)
    assert not_found.value.reason == "target_not_found" and "\n" not in str(not_found.value)
    with pytest.raises(PerceptionError) as unknown:
        find_target(frame, "unicorn", detector, segment, segment_objects, shapes)
    assert unknown.value.reason == "unknown_category" and "banana" in str(unknown.value)

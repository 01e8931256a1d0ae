"""Category mode's target (perception.category.find_target) on rendered scenes, with the shipped weights."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from perception.category import MIN_PIECE_SHARE, find_target, neck_pieces, touching_groups, touching_pairs
from perception.detector import CATEGORIES, Detection, Detector
from perception.errors import PerceptionError, PerceptionReason
from perception.segmentation import segment, segment_objects
from perception.shape import ShapeClassifier
from perception.types import TargetMask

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


def test_masks_touch_within_the_gap_and_not_across_a_wider_one():
    ell, near, far, inside_box = (np.zeros((40, 60), bool) for _ in range(4))
    ell[10:30, 5:20] = True
    ell[0:10, 5:8] = True  # an L: its box reaches the top of the image
    near[10:30, 21:35] = True  # 2 px from the L
    far[10:30, 40:50] = True  # 6 px from near
    inside_box[0:4, 17:20] = True  # inside the L's box, 7 px from its pixels
    assert touching_pairs([ell, near, far, inside_box]) == [(0, 1)]
    assert touching_pairs([ell, near, far, inside_box], gap_px=6) == [(0, 1), (1, 2)]


def test_masks_touching_in_a_chain_of_three_or_more_form_a_group():
    assert touching_groups(6, [(0, 1), (1, 2), (3, 4)]) == [[0, 1, 2]]
    assert touching_groups(4, [(0, 1), (2, 3), (1, 2)]) == [[0, 1, 2, 3]]
    assert touching_groups(3, []) == []


class NoBox:
    def find(self, frame, category):
        raise PerceptionError(PerceptionReason.TARGET_NOT_FOUND, f"no {category} detected")


def halves(mask: np.ndarray, gap_px: int) -> tuple[np.ndarray, np.ndarray]:
    """The mask cut in two across its long axis, with ``gap_px`` of it taken out between the halves."""
    vs, us = np.nonzero(mask)
    x, y = us - us.mean(), vs - vs.mean()
    angle = 0.5 * np.arctan2(2 * np.mean(x * y), np.mean(x * x) - np.mean(y * y))
    along = x * np.cos(angle) + y * np.sin(angle)
    first, second = np.zeros_like(mask), np.zeros_like(mask)
    first[vs[along < -gap_px / 2], us[along < -gap_px / 2]] = True
    second[vs[along > gap_px / 2], us[along > gap_px / 2]] = True
    return first, second


def test_an_object_cut_in_two_is_found_as_the_pair_of_its_pieces(shapes):
    # The two halves together have a horse's shape, more surely than the front half alone (the weights of
    # 69c28a3: 0.98 against 0.77; the back half reads "other").
    frame, ids, objects = render("randomised", "cluttered", 7121, "horse")
    horse = next(k for k, c in objects if c == "horse")
    others = [TargetMask(ids == k, 0.9, "point") for k, c in objects if k != horse]

    def cut_objects(pieces):
        return lambda frame: [TargetMask(piece, 0.9, "point") for piece in pieces] + others

    target = find_target(frame, "horse", NoBox(), segment, cut_objects(halves(ids == horse, 1)), shapes)
    assert target.found_by == "shape" and target.detection.confidence >= 0.9
    assert iou(target.mask.mask, ids == horse) >= 0.95
    # Halves a finger's width apart are two things: never offered as one, at most a half is taken.
    apart = halves(ids == horse, 12)
    try:
        taken = find_target(frame, "horse", NoBox(), segment, cut_objects(apart), shapes).mask.mask
    except PerceptionError as exc:
        assert exc.reason == "target_not_found"
    else:
        assert any(np.array_equal(taken, half) for half in apart)


def disc(shape: tuple[int, int], centre: tuple[int, int], radius: int) -> np.ndarray:
    v, u = np.ogrid[: shape[0], : shape[1]]
    return (u - centre[0]) ** 2 + (v - centre[1]) ** 2 <= radius ** 2


def test_a_mask_with_a_neck_is_cut_at_it_and_one_without_is_not():
    left, right = disc((60, 100), (25, 30), 14), disc((60, 100), (70, 30), 12)
    neck = np.zeros_like(left)
    neck[28:32, 25:70] = True  # 4 px wide, between the two discs' centres
    pieces = neck_pieces(left | right | neck)
    assert len(pieces) == 2
    assert sorted(max(iou(p, d) for p in pieces) >= 0.9 for d in (left, right)) == [True, True]
    assert not (pieces[0] & pieces[1]).any() and np.array_equal(pieces[0] | pieces[1], left | right | neck)
    ellipse = np.zeros((60, 100), np.uint8)
    cv2.ellipse(ellipse, (50, 30), (35, 14), 20, 0, 360, 1, -1)
    assert neck_pieces(ellipse > 0) == []
    # A lobe too small to be an object of its own (a limb) leaves the mask whole.
    limb = disc((60, 100), (58, 30), 5)
    limb_neck = np.zeros_like(left)
    limb_neck[29:31, 25:58] = True
    assert np.count_nonzero(limb) < MIN_PIECE_SHARE * np.count_nonzero(left | limb | limb_neck)
    assert neck_pieces(left | limb | limb_neck) == []


def test_a_mango_in_one_mask_with_a_dinosaur_is_found_as_its_piece(shapes):
    # Randomised cluttered scene 6025 (a tuning seed of eval_category_search): the segmenter takes the mango
    # and the dinosaur it touches as one object, which reads as neither.
    spec, variation = world_scene("randomised", "cluttered", 6025)
    with sim.SimWorkcell(scene=spec, seed=6025, variation=variation) as cell:
        frame, ids = cell.robot.camera.capture(), cell.segmentation()
        mango = ids == next(o.id for o in cell.objects if o.category == "mango")
    assert max(iou(m.mask, mango) for m in segment_objects(frame)) < 0.7
    target = find_target(frame, "mango", NoBox(), segment, segment_objects, shapes)
    assert target.found_by == "shape" and iou(target.mask.mask, mango) >= 0.8


def test_a_ring_cut_into_pieces_at_its_stripes_is_found_as_their_group(shapes):
    # A striped tape alone on the table (randomised single scene 7001): the segmenter cut it into eight pieces,
    # no one of them or pair of them reads as a tape, all of them together do (0.94).
    frame, ids, objects = render("randomised", "single", 7001, "tape")
    ring = ids == next(k for k, c in objects if c == "tape")
    vs, us = np.nonzero(ring)
    sector = ((np.arctan2(vs - vs.mean(), us - us.mean()) + np.pi) / (2 * np.pi) * 6).astype(int) % 6
    pieces = [np.zeros_like(ring) for _ in range(6)]
    for k, piece in enumerate(pieces):
        piece[vs[sector == k], us[sector == k]] = True
    target = find_target(frame, "tape", NoBox(), segment, lambda f: [TargetMask(p, 0.9, "point") for p in pieces], shapes)
    assert target.found_by == "shape" and iou(target.mask.mask, ring) >= 0.95
    # Only pieces that touch join: with every other sector left out nothing touches, and no piece is a tape.
    with pytest.raises(PerceptionError) as apart:
        find_target(frame, "tape", NoBox(), segment, lambda f: [TargetMask(p, 0.9, "point") for p in pieces[::2]], shapes)
    assert apart.value.reason == "target_not_found"

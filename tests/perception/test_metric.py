"""Rectangle metric: hand-computed IoUs and angle differences, including the pi wrap-around."""
from __future__ import annotations

import math

import numpy as np
import pytest

from perception.metric import GraspRectangle, angle_difference, grasp_matches, is_grasp_correct, max_iou
from perception.types import Grasp2D


def box(u0, v0, u1, v1) -> GraspRectangle:
    """Axis-aligned rectangle with its grasp axis along +u (Cornell corner order)."""
    return GraspRectangle(np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]], dtype=float))


def test_integer_rectangles_rasterise_to_exactly_their_area():
    r = box(0, 0, 10, 4)
    assert r.rasterise((-2, -2), (10, 15)).sum() == 40
    assert (r.length, r.jaw, r.angle, r.center) == (10, 4, 0.0, (5.0, 2.0))


@pytest.mark.parametrize("shift,expected_iou", [
    (0, 1.0),
    (5, 20 / 60),  # 5x4 overlap of two 10x4 rectangles
    (6, 16 / 64),  # exactly 0.25: not correct, the threshold is strict
    (10, 0.0),  # touching edges share no pixel
])
def test_iou_of_shifted_rectangles_is_the_hand_computed_value(shift, expected_iou):
    a, b = box(0, 0, 10, 4), box(shift, 0, 10 + shift, 4)
    assert a.iou(b) == pytest.approx(expected_iou)
    assert is_grasp_correct(a, [b]) == (expected_iou > 0.25)


def test_iou_of_nested_and_crossing_rectangles():
    assert box(0, 0, 10, 10).iou(box(0, 0, 5, 10)) == pytest.approx(0.5)
    crossing = box(0, 4, 12, 8).iou(box(4, 0, 8, 12))  # a plus sign: 4x4 centre, 48 + 48 - 16 union
    assert crossing == pytest.approx(16 / 80)


def test_rotated_rectangle_matches_itself_and_has_its_area():
    r = GraspRectangle.from_center((50.0, 40.0), math.radians(30), 40.0, 20.0)
    assert r.iou(r) == 1.0
    assert r.rasterise((0, 0), (100, 100)).sum() == pytest.approx(800, rel=0.03)
    assert r.angle == pytest.approx(math.radians(30)) and r.length == pytest.approx(40.0)


def test_angle_difference_wraps_at_pi():
    assert math.degrees(angle_difference(math.radians(89), math.radians(-89))) == pytest.approx(2.0)
    assert math.degrees(angle_difference(math.radians(10), math.radians(190))) == pytest.approx(0.0, abs=1e-9)
    assert math.degrees(angle_difference(math.radians(0), math.radians(90))) == pytest.approx(90.0)
    assert math.degrees(angle_difference(math.radians(-75), math.radians(75))) == pytest.approx(30.0)


def test_angle_threshold_of_30_degrees_with_wrap_around():
    gt = GraspRectangle.from_center((50.0, 50.0), math.radians(88), 40.0, 20.0)
    assert is_grasp_correct(Grasp2D((50.0, 50.0), math.radians(-88), 40.0, 0.9), [gt])  # 4 degrees apart
    assert is_grasp_correct(Grasp2D((50.0, 50.0), math.radians(-63), 40.0, 0.9), [gt])  # 29 degrees
    assert not is_grasp_correct(Grasp2D((50.0, 50.0), math.radians(-60), 40.0, 0.9), [gt])  # 32 degrees
    assert max_iou(Grasp2D((50.0, 50.0), math.radians(-60), 40.0, 0.9), [gt]) == 0.0


def test_reversed_corner_order_is_the_same_grasp():
    a = box(0, 0, 10, 4)
    b = GraspRectangle(a.points[[1, 0, 3, 2]])
    assert angle_difference(a.angle, b.angle) == pytest.approx(0.0)
    assert a.iou(b) == 1.0


def test_prediction_counts_if_any_ground_truth_matches():
    gts = [box(100, 100, 120, 110), GraspRectangle.from_center((30.0, 30.0), math.radians(45), 30.0, 15.0)]
    hit = Grasp2D((31.0, 29.0), math.radians(40), 30.0, 0.8)  # jaw 15 = width / 2
    assert is_grasp_correct(hit, gts)
    assert not is_grasp_correct(Grasp2D((60.0, 60.0), math.radians(45), 30.0, 0.8), gts)


def test_grasp_matches_takes_ground_truth_as_an_array_of_rows():
    rows = np.array([[30.0, 30.0, math.radians(45), 30.0, 15.0], [100.0, 100.0, 0.0, 20.0, 10.0]])
    assert grasp_matches(Grasp2D((31.0, 29.0), math.radians(40), 30.0, 0.8), rows)
    assert not grasp_matches(Grasp2D((31.0, 29.0), math.radians(-40), 30.0, 0.8), rows)

"""Algorithm 1 (geometry-based correction) on synthetic masks."""
from __future__ import annotations

import math

import numpy as np
import pytest

from perception.correction import CorrectionParams, correct_grasp
from perception.types import Grasp2D, TargetMask


def rotated_rectangle_mask(shape, centre, closing_length, other_length, closing_angle) -> np.ndarray:
    """Pixels whose centre lies in a rectangle with its ``closing_length`` side along ``closing_angle`` (+u to +v)."""
    vs, us = np.mgrid[0:shape[0], 0:shape[1]]
    du, dv = us - centre[0], vs - centre[1]
    along = du * math.cos(closing_angle) + dv * math.sin(closing_angle)
    across = -du * math.sin(closing_angle) + dv * math.cos(closing_angle)
    return (np.abs(along) < closing_length / 2) & (np.abs(across) < other_length / 2)


def test_rotated_rectangle_gets_its_centre_angle_and_width_plus_margin():
    true_centre, true_angle, true_width = (100.3, 90.7), math.radians(20), 24.0
    mask = rotated_rectangle_mask((200, 220), true_centre, true_width, 40.0, true_angle)
    predicted = Grasp2D((105.0, 95.0), math.radians(32), 50.0, 0.8)
    params = CorrectionParams(margin_px=25.0, max_width_px=150.0)
    result = correct_grasp(predicted, TargetMask(mask, 1.0, "point"), params)
    assert result.corrected and result.reason == "corrected" and result.raw == predicted
    g = result.grasp
    assert math.dist(g.center, true_centre) <= 1.0
    assert abs(math.degrees(g.angle - true_angle)) <= 1.0
    assert abs(g.width - (true_width + 25.0)) <= 1.0
    assert g.quality == 0.8 and not result.width_clipped and not result.crop_touches_border


def test_l_shape_grasp_on_one_arm_is_centred_on_that_arm():
    mask = np.zeros((200, 200), bool)
    mask[40:60, 40:140] = True  # horizontal arm, 20 px thick
    mask[40:140, 40:60] = True  # vertical arm
    predicted = Grasp2D((110.0, 53.0), math.radians(95), 40.0, 0.6)
    result = correct_grasp(predicted, mask, CorrectionParams(margin_px=10.0))
    g = result.grasp
    assert result.corrected
    assert math.dist(g.center, (110.0, 49.5)) <= 1.0
    assert abs(abs(math.degrees(g.angle)) - 90.0) <= 1.0
    assert abs(g.width - (20 + 10)) <= 1.0


def test_ring_whose_centroid_lies_in_its_hole_keeps_the_raw_grasp():
    # Re-centring on the centroid would put the grasp in the ring's hole and span the whole ring.
    vs, us = np.mgrid[0:200, 0:200]
    r = np.hypot(us - 100.0, vs - 100.0)
    mask = (r >= 30) & (r <= 40)  # 10 px wall
    predicted = Grasp2D((136.0, 101.0), 0.05, 30.0, 0.7)
    result = correct_grasp(predicted, TargetMask(mask, 1.0, "point"), CorrectionParams(margin_px=25.0))
    assert not result.corrected and result.reason == "centroid_in_hole"
    assert result.grasp == predicted


def test_a_speck_of_missing_pixels_under_the_centroid_is_no_hole():
    mask = rotated_rectangle_mask((200, 220), (100.0, 100.0), 40.0, 60.0, 0.0)
    mask[99:101, 99:102] = False  # a depth drop-out where the centroid falls
    predicted = Grasp2D((104.0, 100.0), 0.0, 30.0, 0.7)
    result = correct_grasp(predicted, TargetMask(mask, 1.0, "point"), CorrectionParams(margin_px=10.0))
    assert result.corrected and math.dist(result.grasp.center, (100.0, 100.0)) <= 1.5
    mask[90:111, 92:109] = False  # a hole of 357 px is a ring's
    assert correct_grasp(predicted, TargetMask(mask, 1.0, "point"), CorrectionParams(margin_px=10.0)).reason == "centroid_in_hole"


def _bowl(radius: float = 40.0, wall: float = 8.0):
    """A round container seen from above: the mask is the whole disc, its inside the floor within the wall."""
    vs, us = np.mgrid[0:200, 0:200]
    r = np.hypot(us - 100.0, vs - 100.0)
    return r <= radius, r < radius - wall


def test_a_round_containers_wall_grasp_is_kept_not_moved_to_its_floor():
    # Re-centring on the centroid would span the whole bowl, whose curved walls slip out of the fingers.
    mask, inside = _bowl()
    on_wall = Grasp2D((136.0, 101.0), 0.05, 30.0, 0.7)
    result = correct_grasp(on_wall, TargetMask(mask, 1.0, "point", inside=inside), CorrectionParams(margin_px=25.0))
    assert not result.corrected and result.reason == "centroid_in_container"
    assert result.grasp == on_wall
    # without the inside (a solid disc of the same outline) the grasp is centred as usual
    solid = correct_grasp(on_wall, TargetMask(mask, 1.0, "point"), CorrectionParams(margin_px=25.0))
    assert solid.corrected and math.dist(solid.grasp.center, (100.0, 100.0)) <= 2.0


def test_an_open_box_is_grasped_across_its_narrow_side_through_its_middle():
    # A box's outline fills its minimum-area rectangle: held outside its walls, across, as the lift grasps it.
    angle = math.radians(25)
    mask = rotated_rectangle_mask((200, 220), (100.0, 100.0), 50.0, 70.0, angle)
    inside = rotated_rectangle_mask((200, 220), (100.0, 100.0), 40.0, 60.0, angle)
    at_one_end = Grasp2D((100.0 - 28 * math.sin(angle), 100.0 + 28 * math.cos(angle)), angle + 1.2, 20.0, 0.7)
    target = TargetMask(mask, 1.0, "point", inside=inside)
    result = correct_grasp(at_one_end, target, CorrectionParams(margin_px=10.0))
    assert result.corrected and result.reason == "across_box"
    g = result.grasp
    assert math.dist(g.center, (100.0, 100.0)) <= 1.0
    assert math.degrees(abs(math.remainder(g.angle - angle, math.pi))) <= 2.0
    assert abs(g.width - (50 + 10)) <= 2.0
    # a box wider than the gripper opens keeps the raw grasp
    narrow = correct_grasp(at_one_end, target, CorrectionParams(margin_px=10.0, max_width_px=55.0))
    assert not narrow.corrected and narrow.reason == "centroid_in_container" and narrow.grasp == at_one_end


def test_l_shape_corner_grasp_changes_angle_by_at_most_the_threshold():
    mask = np.zeros((200, 200), bool)
    mask[40:60, 40:140] = True
    mask[40:140, 40:60] = True
    predicted = Grasp2D((52.0, 52.0), math.radians(45), 40.0, 0.6)
    result = correct_grasp(predicted, mask)
    change = abs((result.grasp.angle - predicted.angle + math.pi / 2) % math.pi - math.pi / 2)
    assert math.degrees(change) <= 30.0 + 1e-9
    assert result.grasp.width <= CorrectionParams().max_width_px


def test_mask_running_through_the_crop_border_still_aligns_across_the_bar():
    mask = np.zeros((200, 200), bool)
    mask[90:110, :] = True  # a bar along u, much longer than the crop
    predicted = Grasp2D((100.0, 104.0), math.radians(80), 40.0, 0.5)
    result = correct_grasp(predicted, mask, CorrectionParams(margin_px=5.0))
    g = result.grasp
    assert result.corrected and result.crop_touches_border
    assert abs(g.center[1] - 99.5) <= 1.0
    assert abs(abs(math.degrees(g.angle)) - 90.0) <= 1.0
    assert abs(g.width - (20 + 5)) <= 1.0


def test_width_is_bounded_by_the_gripper():
    mask = np.zeros((200, 200), bool)
    mask[50:150, 90:110] = True  # 100 px along the grasp axis (v)
    result = correct_grasp(Grasp2D((100.0, 100.0), math.radians(90), 40.0, 0.5), mask,
                           CorrectionParams(max_width_px=60.0))
    assert result.corrected and result.width_clipped and result.grasp.width == pytest.approx(60.0)


def test_angle_beyond_the_threshold_keeps_the_predicted_angle():
    mask = rotated_rectangle_mask((200, 200), (100, 100), 24.0, 36.0, 0.0)
    predicted = Grasp2D((100.0, 100.0), math.radians(40), 80.0, 0.5)
    result = correct_grasp(predicted, mask)
    assert result.corrected and result.reason == "angle_kept"
    assert result.grasp.angle == pytest.approx(math.radians(40))
    assert math.dist(result.grasp.center, (100, 100)) <= 1.0


@pytest.mark.parametrize("grasp,mask,reason", [
    (Grasp2D((20.0, 20.0), 0.0, 30.0, 0.5), rotated_rectangle_mask((200, 200), (150, 150), 20, 20, 0), "empty_crop"),
    (Grasp2D((-500.0, 20.0), 0.0, 30.0, 0.5), np.ones((200, 200), bool), "empty_crop"),
    (Grasp2D((100.0, 100.0), 0.0, 30.0, 0.5), np.pad(np.ones((1, 6), bool), ((100, 99), (97, 97))), "sliver"),
    (Grasp2D((100.0, 100.0), float("nan"), 30.0, 0.5), np.ones((200, 200), bool), "bad_grasp"),
    (Grasp2D((100.0, 100.0), 0.0, 30.0, 0.5), np.ones((200, 200, 3), bool), "bad_mask"),
])
def test_degenerate_cases_return_the_raw_grasp_with_a_reason(grasp, mask, reason):
    result = correct_grasp(grasp, mask)
    assert not result.corrected and result.reason == reason and result.grasp is grasp

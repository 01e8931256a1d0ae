"""The box prompt: which of the objects in a box it means, by fit, by lying within it, and by votes."""
from __future__ import annotations

import numpy as np

from perception.segmentation import BoxPrompt
from perception.segmentation.box import box_candidates, box_iou, box_region, vote, working_box
from perception.segmentation.inputs import SegmentationParams
from perception.segmentation.region import Region
from perception.segmentation.scene import prepare
from synthetic_rgbd import empty_table, height_field_frame

PARAMS = SegmentationParams()
RED, BLUE, YELLOW = (200, 40, 40), (40, 60, 200), (220, 200, 40)


def _full(region: Region, shape=(60, 80)) -> np.ndarray:
    out = np.zeros(shape, bool)
    out[region.rows, region.cols] = region.mask
    return out


def test_box_iou():
    assert box_iou((0, 0, 10, 10), (0, 0, 10, 10)) == 1.0
    assert box_iou((0, 0, 10, 10), (10, 0, 20, 10)) == 0.0
    assert abs(box_iou((0, 0, 10, 10), (5, 0, 15, 10)) - 1 / 3) < 1e-12


def test_the_box_is_taken_to_working_pixels_and_clipped_to_the_image():
    heights, rgb = empty_table()
    scene = prepare(height_field_frame(heights, rgb), PARAMS)
    assert working_box(scene, BoxPrompt(-10, 20, 400, 60)) == (0.0, 10.0, 80.0, 30.0)


def test_votes_are_the_mean_over_the_regions_pixels_with_the_prior_of_zeros():
    heights, rgb = empty_table()
    scene = prepare(height_field_frame(heights, rgb), PARAMS)
    mask = np.zeros((10, 10), bool)
    mask[2:5, 2:5] = True
    region = Region(mask, 20, 30)
    votes = np.array([[2 * 33, 2 * 23, 0.9], [2 * 34, 2 * 24, 0.6], [2 * 38, 2 * 28, 1.0]])  # the last is off it
    assert abs(vote(scene, region, votes, prior=4.0) - 1.5 / 6) < 1e-12


def test_a_loose_box_round_an_object_on_a_bigger_one_means_the_one_on_top():
    heights, rgb = empty_table()
    heights[20:100, 20:140], rgb[20:100, 20:140] = 0.03, RED
    heights[45:75, 60:100], rgb[45:75, 60:100] = 0.07, BLUE
    scene = prepare(height_field_frame(heights, rgb), PARAMS)
    loose = BoxPrompt(54, 39, 106, 81)  # a detector's box: the object on top with the base around it
    candidates = box_candidates(scene, loose, PARAMS)
    assert any(not c.in_box for c in candidates), "the base must be a candidate for this test to mean anything"
    chosen = _full(box_region(scene, loose, PARAMS))
    assert chosen[30, 40] and not chosen[15, 15]
    assert np.count_nonzero(chosen) <= 15 * 20 + 4


def test_of_the_objects_within_the_box_the_votes_pick_one_else_the_best_fit():
    heights, rgb = empty_table()
    heights[30:90, 30:90], rgb[30:90, 30:90] = 0.04, RED  # large
    heights[50:86, 94:130], rgb[50:86, 94:130] = 0.04, YELLOW  # smaller, in the same box, more than a speck
    scene = prepare(height_field_frame(heights, rgb), PARAMS)
    box = (28, 28, 132, 92)
    assert _full(box_region(scene, BoxPrompt(*box), PARAMS))[30, 30]  # the large one fits the box better
    votes = np.array([[112.0, 68.0, 0.9], [104.0, 60.0, 0.8], [60.0, 60.0, 0.1], [40.0, 40.0, 0.1]])  # (u, v, p)
    chosen = _full(box_region(scene, BoxPrompt(*box, votes=votes), PARAMS))
    assert chosen[34, 56] and not chosen[30, 30]

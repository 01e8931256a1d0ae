"""Separation: a grown region holding two objects of one colour is cut in two; one object stays whole."""
from __future__ import annotations

import numpy as np

from perception.segmentation.inputs import SegmentationParams
from perception.segmentation.region import Region
from perception.segmentation.scene import prepare
from perception.segmentation.separation import enclosed_area, split_at_necks, without_gap_neighbours
from synthetic_rgbd import empty_table, height_field_frame

PARAMS = SegmentationParams()


def _two_squares(neck_width: int) -> np.ndarray:
    mask = np.zeros((30, 50), bool)
    mask[5:25, 3:23] = True
    mask[5:25, 27:47] = True
    if neck_width:
        mask[14 : 14 + neck_width, 23:27] = True
    return mask


def test_two_blobs_joined_by_a_thin_neck_come_apart():
    region = Region(_two_squares(neck_width=2), 7, 11)
    blobs = split_at_necks(region, PARAMS)
    assert len(blobs) == 2
    left = next(b for b in blobs if b.contains((7 + 15, 11 + 10)))
    right = next(b for b in blobs if b.contains((7 + 15, 11 + 37)))
    assert left is not right
    assert not np.any(left.mask & right.mask)
    assert np.array_equal(left.mask | right.mask, region.mask)  # the neck goes with one side, nothing is lost
    assert (left.i0, left.j0) == (7, 11)


def test_a_wide_join_and_pieces_already_apart_stay_one_object():
    assert len(split_at_necks(Region(_two_squares(neck_width=12), 0, 0), PARAMS)) == 1
    apart = Region(_two_squares(neck_width=0), 0, 0)  # joined by growth across an occluder
    assert split_at_necks(apart, PARAMS) == [apart]


def test_enclosed_area_counts_what_the_outline_closes_round():
    ring = np.zeros((12, 12), bool)
    ring[1:11, 1:11] = True
    ring[3:9, 3:9] = False
    assert enclosed_area(ring) == 36
    ring[5, 9:11] = False  # opened on one side: nothing is enclosed
    assert enclosed_area(ring) == 0


def _scene_of_two_red_boxes(between_height: float):
    """Two red boxes 4 camera px (2 working px) apart, with the table or a higher object between them."""
    heights, rgb = empty_table()
    heights[30:70, 20:60], rgb[30:70, 20:60] = 0.03, (200, 40, 40)
    heights[30:70, 64:104], rgb[30:70, 64:104] = 0.03, (200, 40, 40)
    if between_height:
        heights[30:70, 60:64], rgb[30:70, 60:64] = between_height, (40, 60, 200)
    scene = prepare(height_field_frame(heights, rgb), PARAMS)
    mask = np.zeros(scene.foreground.shape, bool)
    mask[15:35, 10:30] = mask[15:35, 32:52] = True  # what the gap rule joined: both boxes
    return scene, Region(mask[10:40, 5:57], 10, 5)


def test_a_look_alike_across_table_is_left_out_of_a_click():
    scene, region = _scene_of_two_red_boxes(between_height=0.0)
    kept = without_gap_neighbours(scene, region, (25, 15), PARAMS)
    assert kept.contains((25, 15)) and not kept.contains((25, 45))
    assert np.count_nonzero(kept.mask) == 20 * 20


def test_pieces_apart_across_something_higher_stay_together():
    scene, region = _scene_of_two_red_boxes(between_height=0.06)
    kept = without_gap_neighbours(scene, region, (25, 15), PARAMS)
    assert np.array_equal(kept.mask, region.mask)

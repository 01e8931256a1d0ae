"""Finishing: hole filling, the mask's score, the return to camera resolution and the trim to the foreground."""
from __future__ import annotations

import cv2
import numpy as np

from perception.segmentation.finishing import fill_holes, mask_score, to_camera_resolution, trim_to_foreground
from perception.segmentation.inputs import SegmentationParams
from perception.segmentation.region import Region
from perception.segmentation.scene import prepare
from synthetic_rgbd import empty_table, height_field_frame

PARAMS = SegmentationParams()
RED = (200, 40, 40)


def _block_scene(holes: bool = False):
    """A red block (working rows 10..50, columns 10..70); with ``holes``, 8x8 working px of it lack depth
    and a 4x4 working px window shows the table through it."""
    heights, rgb = empty_table()
    heights[20:100, 20:140], rgb[20:100, 20:140] = 0.03, RED
    if holes:
        heights[40:56, 40:56] = np.nan
        heights[40:48, 100:108] = 0.0
        rgb[40:48, 100:108] = empty_table()[1][40:48, 100:108]
    frame = height_field_frame(heights, rgb)
    return frame, prepare(frame, PARAMS)


def test_sensor_holes_and_specks_are_filled_a_window_onto_the_table_is_not():
    _, scene = _block_scene(holes=True)
    mask = scene.foreground.copy()
    mask[30, 30] = False  # a speck the graph left out
    assert not mask[24, 24] and not mask[22, 52]  # the depth hole and the window
    filled = fill_holes(scene, Region(mask[10:50, 10:70], 10, 10), PARAMS)
    assert filled.contains((30, 30)) and filled.contains((24, 24))
    assert not filled.contains((22, 52))


def test_a_mask_along_the_objects_edges_scores_higher_than_one_cut_through_it():
    _, scene = _block_scene()
    whole = Region(scene.foreground[5:55, 5:75].copy(), 5, 5)
    cut = whole.mask.copy()
    cut[:, 30:] = False  # the block's left half: its right edge runs through linked pixels
    assert mask_score(scene, whole) > 0.95
    assert mask_score(scene, Region(cut, 5, 5)) < mask_score(scene, whole) - 0.1


def test_the_camera_mask_is_centred_on_the_sampled_pixels():
    mask = np.zeros((10, 10), bool)
    mask[3:7, 2:5] = True
    region = Region(mask, 20, 30)
    camera = to_camera_resolution(region, 120, 160, scale=2)
    rows, cols = np.nonzero(mask)
    assert np.array_equal(camera[2 * (rows + 20), 2 * (cols + 30)], np.ones(rows.size, bool))
    v, u = np.nonzero(camera)
    # working pixel j sampled camera pixel 2 j: the mask's centre scales by 2 (a plain repeat adds half a pixel)
    assert abs(v.mean() - 2 * (rows.mean() + 20)) < 1e-9 and abs(u.mean() - 2 * (cols.mean() + 30)) < 1e-9
    assert np.array_equal(to_camera_resolution(region, 40, 50, scale=1)[20:30, 30:40], mask)


def test_the_camera_mask_loses_its_pixels_on_the_table():
    frame, scene = _block_scene()
    block = np.zeros((120, 160), bool)
    block[20:100, 20:140] = True
    blurred = cv2.dilate(block.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)  # 2 px onto the table
    trimmed = trim_to_foreground(scene, frame, blurred, PARAMS)
    assert not np.any(trimmed & ~block)
    inner = cv2.erode(block.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert np.all(trimmed[inner])

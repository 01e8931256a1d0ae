"""The container rule on height fields: a square cup's floor and rim are one object; a tape's hole,
a floor of another colour and something standing higher inside stay apart."""
from __future__ import annotations

import numpy as np
import pytest

from perception.segmentation import PointPrompt
from perception.segmentation.container import with_container
from perception.segmentation.finishing import fill_holes
from perception.segmentation.inputs import SegmentationParams
from perception.segmentation.point import point_region
from perception.segmentation.scene import prepare
from synthetic_rgbd import empty_table, height_field_frame

PARAMS = SegmentationParams()
RED, SHADED_RED, BLUE = (200, 40, 40), (160, 32, 32), (40, 60, 200)
CENTRE = PointPrompt(80.0, 60.0)  # camera pixel in the middle of the inside
ON_RIM = PointPrompt(44.0, 60.0)


def _square_ring(inside_height: float | None, inside_colour=SHADED_RED):
    """A red square ring 6 cm tall (camera px 20..100 by 40..120, 10 px walls) round an inside at
    ``inside_height`` (None: the table shows)."""
    heights, rgb = empty_table()
    heights[20:100, 40:120], rgb[20:100, 40:120] = 0.06, RED
    if inside_height is None:
        heights[30:90, 50:110] = 0.0
        rgb[30:90, 50:110] = empty_table()[1][30:90, 50:110]
    else:
        heights[30:90, 50:110], rgb[30:90, 50:110] = inside_height, inside_colour
    return prepare(height_field_frame(heights, rgb), PARAMS)


def _rim_pixels(region) -> int:
    full = np.zeros((60, 80), bool)
    full[region.rows, region.cols] = region.mask
    return np.count_nonzero(full[10:50, 20:60]) - np.count_nonzero(full[15:45, 25:55])


def test_a_click_on_a_cups_floor_gives_floor_and_rim():
    scene = _square_ring(inside_height=0.01)
    floor = point_region(scene, CENTRE, PARAMS)
    assert _rim_pixels(floor) == 0, "the floor alone before the rule, else the test means nothing"
    cup = with_container(scene, floor, PARAMS)
    assert _rim_pixels(cup) >= 40 * 40 - 30 * 30 - 4  # all the rim, less its corners' median rounding
    assert cup.contains((30, 40))


@pytest.mark.parametrize("inside_height, inside_colour", [(0.01, BLUE), (0.09, SHADED_RED)], ids=["other-colour", "standing-higher"])
def test_what_lies_inside_a_ring_but_is_not_its_floor_stays_apart(inside_height, inside_colour):
    scene = _square_ring(inside_height, inside_colour)
    inside = point_region(scene, CENTRE, PARAMS)
    assert with_container(scene, inside, PARAMS) is inside


def test_a_cups_inside_seen_from_the_rim_is_filled_a_tapes_stays_open():
    cup = _square_ring(inside_height=0.01)
    rim = point_region(cup, ON_RIM, PARAMS)
    assert not rim.contains((30, 40))
    assert fill_holes(cup, rim, PARAMS).contains((30, 40))
    tape = _square_ring(inside_height=None)
    rim = point_region(tape, ON_RIM, PARAMS)
    assert not fill_holes(tape, rim, PARAMS).contains((30, 40))
    occupied = _square_ring(inside_height=0.09)  # 3 cm above the rim: something standing in the ring
    rim = point_region(occupied, ON_RIM, PARAMS)
    assert not fill_holes(occupied, rim, PARAMS).contains((30, 40))

"""The point prompt: a click selects the object under it, or one just beside it, and nothing on the table."""
from __future__ import annotations

import numpy as np
import pytest

from perception.errors import PerceptionError
from perception.segmentation import PointPrompt
from perception.segmentation.inputs import SegmentationParams
from perception.segmentation.point import nearest_foreground, point_region
from perception.segmentation.scene import prepare
from synthetic_rgbd import empty_table, height_field_frame

PARAMS = SegmentationParams()


@pytest.fixture(scope="module")
def scene():
    """A red box and, 10 working px to its right, a blue one, on the table (camera px: working px * 2)."""
    heights, rgb = empty_table()
    heights[30:70, 20:60], rgb[30:70, 20:60] = 0.03, (200, 40, 40)
    heights[30:70, 80:120], rgb[30:70, 80:120] = 0.05, (40, 60, 200)
    return prepare(height_field_frame(heights, rgb), PARAMS)


def test_a_click_just_beside_an_object_means_it(scene):
    assert nearest_foreground(scene, 25, 31, PARAMS.click_radius) == (25, 29)  # 2 px right of the red box
    assert nearest_foreground(scene, 25, 34, PARAMS.click_radius) is None  # 5 px: on the table


def test_a_click_gives_the_object_under_it_at_working_resolution(scene):
    red = point_region(scene, PointPrompt(41.0, 51.0), PARAMS)  # camera (u, v): working (row v // 2, col u // 2)
    assert red.contains((25, 15)) and not red.contains((25, 45))
    assert np.count_nonzero(red.mask) >= 20 * 20 - 4
    blue = point_region(scene, PointPrompt(2 * 50.0, 2 * 25.0), PARAMS)
    assert blue.contains((25, 50)) and not blue.contains((25, 15))


def test_a_click_on_the_table_is_no_object(scene):
    with pytest.raises(PerceptionError) as err:
        point_region(scene, PointPrompt(2 * 35.0, 2 * 25.0), PARAMS)
    assert err.value.reason == "no_object_at_point"

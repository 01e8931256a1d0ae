"""The shape classifier's crop: metric, turned to the object's long axis, heights from the object's foot."""
from __future__ import annotations

import cv2
import numpy as np
import pytest
from synthetic_rgbd import empty_table, height_field_frame

from perception.shape import CELL_M, CROP_CELLS, HEIGHT_SCALE, shape_crop


def bar_frame(focal: float, yaw_deg: float, top: float = 0.03, floor: float = 0.0, rows: int = 240, cols: int = 320):
    """A 10 x 4 cm bar ``top - floor`` m tall, turned by ``yaw_deg``, standing on a slab ``floor`` m high (a box
    under it), seen ``height_field_frame``'s camera with focal length ``focal``; and the bar's mask."""
    heights, rgb = empty_table(rows, cols)
    px_per_m = focal / 0.7
    centre = (cols / 2, rows / 2)
    if floor > 0:
        heights[:] = floor
    corners = cv2.boxPoints((centre, (0.10 * px_per_m, 0.04 * px_per_m), yaw_deg)).astype(np.int32)
    mask = np.zeros((rows, cols), np.uint8)
    cv2.fillPoly(mask, [corners], 1)
    heights[mask > 0] = top
    return height_field_frame(heights, rgb, focal=focal), mask.astype(bool)


def extent(crop: np.ndarray) -> tuple[int, int]:
    """Cells the crop's mask spans along its rows (columns) and its columns (rows)."""
    rows, cols = np.nonzero(crop[0] > 0.5)
    return int(cols.max() - cols.min() + 1), int(rows.max() - rows.min() + 1)


@pytest.mark.parametrize("focal", [200.0, 400.0])
@pytest.mark.parametrize("yaw", [0.0, 30.0, 105.0])
def test_the_crop_is_metric_and_turned_to_the_long_axis(focal, yaw):
    frame, mask = bar_frame(focal, yaw)
    crop = shape_crop(frame, mask)
    assert crop.shape == (2, CROP_CELLS, CROP_CELLS)
    along, across = extent(crop)
    # 10 cm and 4 cm in 4 mm cells, whatever the camera's pixel scale and the bar's yaw (a cell of slack for the
    # outline's sampling, and the top's 3 cm nearer the camera).
    assert abs(along - 0.10 / CELL_M) <= 2.5 and abs(across - 0.04 / CELL_M) <= 2.5
    # Centred on the grid.
    rows, cols = np.nonzero(crop[0] > 0.5)
    assert abs(rows.mean() - CROP_CELLS / 2) < 1.5 and abs(cols.mean() - CROP_CELLS / 2) < 1.5


def test_heights_are_from_the_objects_foot():
    on_table = shape_crop(*bar_frame(300.0, 20.0, top=0.03))
    on_a_box = shape_crop(*bar_frame(300.0, 20.0, top=0.08, floor=0.05))
    inside = on_table[0] > 0.9
    # The bar's 3 cm, in HEIGHT_SCALE units per metre, whether it lies on the table or 5 cm up on a box.
    assert np.median(on_table[1][inside]) == pytest.approx(0.03 * HEIGHT_SCALE, abs=0.02)
    assert np.median(on_a_box[1][inside]) == pytest.approx(0.03 * HEIGHT_SCALE, abs=0.02)
    assert np.all(on_table[1][on_table[0] < 0.01] == 0.0)  # nothing outside the mask: no neighbour's shape


def test_an_empty_mask_gives_an_empty_crop():
    frame, mask = bar_frame(300.0, 0.0)
    assert not shape_crop(frame, np.zeros_like(mask)).any()

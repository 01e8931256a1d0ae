"""The part graph: depth steps, colour edges and creases cut the foreground into parts."""
from __future__ import annotations

import numpy as np

from perception.segmentation.inputs import SegmentationParams
from perception.segmentation.parts import build_graph, chroma_distance, steep_pixels
from synthetic_rgbd import TABLE_GREY

PARAMS = SegmentationParams()
RED, BLUE = (200, 40, 40), (40, 60, 200)


def _parts(h: np.ndarray, rgb: np.ndarray):
    h = h.astype(np.float32)
    return build_graph(h, h > PARAMS.foreground_height, rgb.astype(np.uint8), PARAMS)[2]


def _two_halves(left_height, right_height, right_colour=RED):
    """Working image: two 20x20 squares side by side on the table."""
    h = np.zeros((40, 60))
    rgb = np.full((40, 60, 3), TABLE_GREY)
    h[10:30, 10:30], rgb[10:30, 10:30] = left_height, RED
    h[10:30, 30:50], rgb[10:30, 30:50] = right_height, right_colour
    return h, rgb


def test_one_colour_at_one_height_is_one_part():
    parts = _parts(*_two_halves(0.03, 0.03))
    label = parts.labels[20, 15]
    assert label > 0 and label == parts.labels[20, 45]
    assert parts.area[label] >= 20 * 40 - 4  # the colour's 3x3 median takes the square's corners


def test_a_depth_step_cuts_and_the_boundary_keeps_the_rise():
    parts = _parts(*_two_halves(0.03, 0.05))
    left, right = parts.labels[20, 15], parts.labels[20, 45]
    assert left > 0 and right > 0 and left != right
    pixels, rise, continuity = parts.neighbours(left)[right]
    assert pixels == 20 and abs(rise - 0.02) < 1e-6
    assert continuity == 0.0  # a 2 cm step is beyond merge_step all along the boundary
    assert abs(parts.mean_h[right] - 0.05) < 1e-6


def test_a_colour_edge_cuts():
    parts = _parts(*_two_halves(0.03, 0.03, right_colour=BLUE))
    assert parts.labels[20, 15] != parts.labels[20, 45]
    assert chroma_distance(parts, parts.labels[10:30, 10:30], parts.labels[10:30, 30:50]) > PARAMS.merge_chroma


def test_a_crease_cuts_though_every_step_across_it_is_small():
    # Two rounded objects of one colour touching: the height dips 12 mm between them in 4 mm steps,
    # each within edge_height, so only the crease filter tells them apart.
    h = np.zeros((40, 60))
    h[10:30, 10:50] = 0.03
    h[10:30, 27:34] = [0.026, 0.022, 0.018, 0.018, 0.018, 0.022, 0.026]
    assert np.max(np.abs(np.diff(h[20, 10:50]))) <= PARAMS.edge_height
    rgb = np.full((40, 60, 3), TABLE_GREY)
    rgb[10:30, 10:50] = RED
    parts = _parts(h, rgb)
    assert parts.labels[20, 15] > 0 and parts.labels[20, 45] > 0
    assert parts.labels[20, 15] != parts.labels[20, 45]


def test_a_ramp_is_steep_a_flat_top_beside_it_is_not():
    h = np.zeros((5, 12))
    h[:, 3:9] = 0.005 * np.arange(1, 7)  # 5 mm per working pixel, beyond wall_slope
    h[:, 9:] = 0.03
    flags = steep_pixels(h, PARAMS.wall_slope)
    assert np.all(flags[:, 3:8])
    assert not np.any(flags[:, 8:]) and not np.any(flags[:, :3])  # the ramp's ends have a flat side

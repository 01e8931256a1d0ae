"""Scene preparation: the support plane (the known table or a fitted one) and the heights above it."""
from __future__ import annotations

import numpy as np

from hardware.types import RGBDFrame
from perception.segmentation.inputs import SegmentationParams
from perception.segmentation.scene import fit_plane, known_plane, plane_coordinate, prepare, unit_rays
from synthetic_rgbd import FIELD_CAMERA_HEIGHT, empty_table, height_field_frame

PARAMS = SegmentationParams()


def test_the_plane_fit_recovers_a_tilted_plane_under_clutter():
    rows, cols, f = 120, 160, 200.0
    K = np.array([[f, 0, cols / 2], [0, f, rows / 2], [0, 0, 1.0]])
    ray_x, ray_y = unit_rays(K, np.arange(cols), np.arange(rows))
    normal = np.array([0.15, -0.3, -1.0])
    normal /= np.linalg.norm(normal)  # towards the camera, which sits 0.6 m from the plane
    distance = 0.6
    # depth z along the ray (x, y, 1) meets normal . p + distance = 0
    depth = (-distance / (normal[0] * ray_x[None, :] + normal[1] * ray_y[:, None] + normal[2])).astype(np.float32)
    depth[30:70, 40:100] -= 0.05  # objects standing on it: a third of the pixels, none on the plane
    T = fit_plane(depth, np.isfinite(depth), ray_x, ray_y, PARAMS)
    assert np.allclose(T[2, :3], normal, atol=1e-3)  # the plane frame's z axis, seen from the camera
    assert abs(T[2, 3] - distance) < 1e-3
    h = plane_coordinate(T, 2, depth, ray_x, ray_y)
    table = np.ones(depth.shape, bool)
    table[30:70, 40:100] = False
    assert np.max(np.abs(h[table])) < 1e-3
    assert np.all(h[~table] > 0.03)


def test_a_pose_that_is_not_rigid_or_puts_the_camera_below_the_table_gives_no_known_plane():
    T = np.eye(4)
    T[2, 3] = 0.7
    assert known_plane(T) is not None
    below = T.copy()
    below[2, 3] = -0.1
    sheared = T.copy()
    sheared[0, 1] = 0.3
    assert known_plane(below) is None and known_plane(sheared) is None and known_plane(None) is None


def _block_scene(pose_height: float):
    heights, rgb = empty_table()
    heights[40:80, 50:110] = 0.05
    rgb[40:80, 50:110] = (200, 40, 40)
    frame = height_field_frame(heights, rgb)
    T = frame.T_base_camera.copy()
    T[2, 3] = pose_height
    return prepare(RGBDFrame(frame.rgb, frame.depth, frame.K, T, 0.0), PARAMS)


def _assert_foreground_is_the_block(scene):
    block = np.zeros(scene.foreground.shape, bool)
    block[20:40, 25:55] = True
    assert not np.any(scene.foreground & ~block)
    assert np.count_nonzero(scene.foreground) >= block.sum() - 4  # the depth's 3x3 median rounds the corners


def test_heights_are_measured_above_the_known_table():
    scene = _block_scene(FIELD_CAMERA_HEIGHT)
    assert np.allclose(scene.T_plane_camera[2, 3], FIELD_CAMERA_HEIGHT)  # the pose itself, not a fit
    assert np.allclose(scene.height[22:38, 27:53], 0.05, atol=1e-4)  # working pixels: camera's / 2
    _assert_foreground_is_the_block(scene)


def test_a_pose_whose_table_carries_nothing_gives_way_to_a_fitted_plane():
    scene = _block_scene(FIELD_CAMERA_HEIGHT + 0.5)  # this table would lie 0.5 m below the real one
    assert abs(scene.T_plane_camera[2, 3] - FIELD_CAMERA_HEIGHT) < 1e-3
    assert np.allclose(scene.height[22:38, 27:53], 0.05, atol=1e-3)
    _assert_foreground_is_the_block(scene)


def test_a_dark_surface_whose_stereo_depth_is_mostly_missing_stays_in_the_foreground():
    heights, rgb = empty_table()
    heights[30:90, 40:120], rgb[30:90, 40:120] = 0.04, (10, 10, 90)  # a dark blue block
    rng = np.random.default_rng(3)
    dark = np.zeros(heights.shape, bool)
    dark[30:90, 40:120] = rng.random((60, 80)) < 0.7  # a stereo sensor loses 70 % of the readings there
    heights[dark] = np.nan
    scene = prepare(height_field_frame(heights, rgb), PARAMS)
    inside = scene.foreground[17:43, 22:58]  # working pixels of the block, 2 px from its edges
    assert inside.mean() > 0.98
    assert abs(np.nanmedian(scene.height[17:43, 22:58]) - 0.04) < 0.003


def test_a_hole_across_an_objects_edge_stays_a_hole():
    heights, rgb = empty_table()
    heights[30:90, 40:120], rgb[30:90, 40:120] = 0.06, (200, 40, 40)
    heights[30:90, 34:42] = np.nan  # the stereo shadow left of the block, and its first columns
    scene = prepare(height_field_frame(heights, rgb), PARAMS)
    band = scene.height[15:45, 16:22]
    # a hole filled across the edge would read a height between the table's and the block's
    assert not np.any((band > 0.01) & (band < 0.05))
    assert scene.foreground[15:45, 22:58].all()

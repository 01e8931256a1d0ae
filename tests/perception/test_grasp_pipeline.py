"""Pre-processing, crop transform, post-processing and mask-guided selection."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from perception.bench import synthetic_box_scene
from perception.errors import PerceptionError
from perception.grasp_net import GraspNetwork
from perception.postprocess import (PostprocessParams, find_peaks, maps_to_camera, net_targets,
                                    postprocess_net_output, wrap_angle)
from perception.preprocess import CropTransform, fill_depth_holes, preprocess
from perception.selection import LONG_MASK_END_DISCOUNT, middle_weight, select_grasps
from perception.types import GraspMaps, TargetMask

torch.set_num_threads(1)

REFERENCE = Path(__file__).resolve().parents[2].parent / "shared/models/grconvnet3-cornell-rgbd-ch16.pt"


def test_crop_transform_maps_net_pixels_back_to_camera_pixels_exactly():
    crop = CropTransform.centered((480, 640))
    assert (crop.u0, crop.v0, crop.size) == (208, 128, 224)
    image = np.zeros((480, 640), np.float32)
    image[300, 250] = 1.0  # (u, v) = (250, 300)
    y, x = np.argwhere(crop.crop(image) == 1.0)[0]
    assert crop.net_to_camera(x, y) == (250, 300)

    zoom = CropTransform.around((700, 500), (1024, 1024), crop_size=1024)
    assert (zoom.u0, zoom.v0, zoom.scale) == (0, 0, 224 / 1024)
    x, y = zoom.camera_to_net(np.array([0.0, 511.5, 1023.0]), np.array([0.0, 511.5, 1023.0]))
    u, v = zoom.net_to_camera(x, y)
    np.testing.assert_allclose(u, [0, 511.5, 1023.0])
    np.testing.assert_allclose(x, [-0.5 + 0.5 * 224 / 1024, 111.5, 223.5 - 0.5 * 224 / 1024])

    edge = CropTransform.around((630, 5), (480, 640))
    assert (edge.u0, edge.v0) == (640 - 224, 0)
    with pytest.raises(PerceptionError, match="does not fit"):
        CropTransform.around((10, 10), (100, 640))


def test_preprocess_normalises_like_gr_convnet_and_fills_depth_holes():
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)
    depth = np.full((480, 640), 0.8, np.float32)
    depth[240, 320] = 0.0
    depth[241, 320] = np.nan
    depth[100:120, 250:260] = 2.5  # 1.7 m above the mean after centring: clipped
    crop = CropTransform.centered((480, 640))
    x = preprocess(rgb, depth, crop)
    assert x.shape == (4, 224, 224) and x.dtype == np.float32 and np.isfinite(x).all()
    rows, cols = crop.camera_slices
    expected_rgb = rgb[rows, cols].astype(np.float32) / 255
    np.testing.assert_allclose(x[1:], (expected_rgb - expected_rgb.mean()).transpose(2, 0, 1), atol=1e-5)
    assert abs(x[0].mean()) < 1e-3 and x[0].max() <= 1.0
    # the holes got the surrounding 0.8 m, so they read like their neighbours
    assert x[0, 240 - 128, 320 - 208] == pytest.approx(x[0, 10, 10])


def test_fill_depth_holes_uses_the_nearest_valid_reading_and_refuses_all_missing_depth():
    depth = np.array([[1.0, 0.0, 0.0, 2.0], [np.nan, 1.0, 2.0, np.inf]], np.float32)
    filled = fill_depth_holes(depth)
    np.testing.assert_allclose(filled, [[1, 1, 2, 2], [1, 1, 2, 2]])
    rgb = np.zeros((480, 640, 3), np.uint8)
    with pytest.raises(PerceptionError) as info:
        preprocess(rgb, np.zeros((480, 640), np.float32), CropTransform.centered((480, 640)))
    assert info.value.reason == "no_depth"


def test_postprocess_angle_convention_width_scale_and_round_trip_of_training_targets():
    theta = np.full((224, 224), 0.4, np.float32)  # project convention: from +u towards +v
    width_px = np.full((224, 224), 56.0, np.float32)
    cos2, sin2, width_label = net_targets(theta, width_px)
    assert sin2[0, 0] == pytest.approx(np.sin(-0.8))  # the network's angle is counter-clockwise (y up)
    raw = np.stack([np.full((224, 224), 0.7, np.float32), cos2, sin2, width_label])
    maps = postprocess_net_output(raw)
    np.testing.assert_allclose(maps.angle, 0.4, atol=1e-5)
    np.testing.assert_allclose(maps.width, 56.0, atol=1e-3)
    assert postprocess_net_output(raw, PostprocessParams(width_scale_px=150.0)).width[0, 0] == pytest.approx(75.0)
    # near the wrap: smoothing sin/cos keeps +-89 degrees a vertical grasp instead of averaging to 0
    near = np.where(np.arange(224)[None, :] % 2 == 0, np.radians(89.0), np.radians(-89.0)) * np.ones((224, 1))
    c, s, _ = net_targets(near, width_px)
    assert abs(postprocess_net_output(np.stack([raw[0], c, s, raw[3]])).angle[100, 100]) > np.radians(85)
    assert wrap_angle(np.pi / 2) == pytest.approx(np.pi / 2) and wrap_angle(-np.pi / 2) == pytest.approx(np.pi / 2)


def test_maps_are_pasted_into_the_camera_image_with_widths_in_camera_pixels():
    net = postprocess_net_output(np.stack([np.full((224, 224), 0.5, np.float32), np.ones((224, 224), np.float32),
                                           np.zeros((224, 224), np.float32), np.full((224, 224), 0.25, np.float32)]))
    crop = CropTransform.around((512, 512), (1024, 1024), crop_size=448)
    maps = maps_to_camera(net, crop)
    assert maps.quality.shape == (1024, 1024)
    assert maps.quality[0, 0] == 0 and maps.quality[512, 512] == pytest.approx(0.5)
    assert maps.width[512, 512] == pytest.approx(0.25 * 112 * 2)


def test_find_peaks_ranks_local_maxima_and_keeps_them_apart():
    q = np.zeros((100, 100), np.float32)
    q[20, 30], q[22, 33], q[70, 80], q[50, 50] = 0.9, 0.8, 0.6, 0.1
    assert find_peaks(q, min_distance=10, threshold=0.2) == [(30, 20), (80, 70)]
    assert find_peaks(q, min_distance=2, threshold=0.0, max_peaks=3) == [(30, 20), (33, 22), (80, 70)]
    plateau = np.zeros((50, 50), np.float32)
    plateau[10:20, 10:20] = 0.5
    assert len(find_peaks(plateau, min_distance=20, threshold=0.2)) == 1


def _maps_with(quality: np.ndarray) -> GraspMaps:
    return GraspMaps(quality.astype(np.float32), np.full(quality.shape, 0.3, np.float32),
                     np.full(quality.shape, 40.0, np.float32))


def test_selection_takes_the_best_grasps_inside_the_mask_only():
    q = np.zeros((120, 160), np.float32)
    q[10, 10] = 1.0  # best of the image, outside the target
    q[60, 80], q[70, 100], q[61, 82] = 0.5, 0.4, 0.45
    mask = np.zeros_like(q, dtype=bool)
    mask[50:80, 70:110] = True
    grasps = select_grasps(_maps_with(q), TargetMask(mask, 1.0, "box"), k=5)
    assert [g.center for g in grasps] == [(80.0, 60.0), (100.0, 70.0)]  # (82, 61) is within 8 px of the best
    assert grasps[0].quality == pytest.approx(0.5) and grasps[0].angle == pytest.approx(0.3)
    assert len(select_grasps(_maps_with(q), mask, k=1)) == 1


def test_end_discount_moves_a_long_masks_best_grasp_towards_its_middle_only():
    q = np.zeros((120, 160), np.float32)
    q[60, 24], q[60, 80] = 0.9, 0.7  # the network prefers the bar's end
    bar = np.zeros_like(q, dtype=bool)
    bar[55:66, 20:141] = True  # 121 x 11 px: elongation about 11
    assert select_grasps(_maps_with(q), bar, k=1)[0].center == (24.0, 60.0)
    best = select_grasps(_maps_with(q), bar, k=1, end_discount=LONG_MASK_END_DISCOUNT)[0]
    assert best.center == (80.0, 60.0) and best.quality == pytest.approx(0.7)
    square = np.zeros_like(bar)
    square[30:91, 20:81] = True  # the same two peaks inside a compact mask: untouched
    q[60, 80] = 0.0
    q[40, 50] = 0.7
    assert select_grasps(_maps_with(q), square, k=1, end_discount=LONG_MASK_END_DISCOUNT)[0].center == (24.0, 60.0)


def test_middle_weight_falls_from_one_at_the_centroid_to_one_minus_the_discount_at_the_ends():
    bar = np.zeros((40, 100), bool)
    bar[18:23, 10:91] = True  # along u, centroid (50, 20), half length 40 px
    vs, us = np.nonzero(bar)
    weight = middle_weight(vs, us, (18, 23, 10, 91), 0.5)
    assert weight.shape == (5, 81)
    assert weight[2, 40] == pytest.approx(1.0)
    assert weight[2, 0] == pytest.approx(0.5) and weight[2, 80] == pytest.approx(0.5)
    assert weight[2, 20] == pytest.approx(1.0 - 0.5 * 0.25)
    blob = np.zeros((40, 100), bool)
    blob[10:30, 40:65] = True  # elongation 1.25
    vs, us = np.nonzero(blob)
    assert middle_weight(vs, us, (10, 30, 40, 65), 0.5) == 1.0


def test_selection_errors_name_the_problem():
    q = np.zeros((50, 50), np.float32)
    with pytest.raises(PerceptionError) as info:
        select_grasps(_maps_with(q), np.zeros((50, 50), bool))
    assert info.value.reason == "no_grasp_in_mask"
    mask = np.zeros((50, 50), bool)
    mask[5:10, 5:10] = True
    with pytest.raises(PerceptionError) as info:
        select_grasps(_maps_with(q), mask)
    assert info.value.reason == "no_grasp_in_mask"
    with pytest.raises(PerceptionError) as info:
        select_grasps(_maps_with(q), np.ones((40, 50), bool))
    assert info.value.reason == "bad_mask"


@pytest.mark.skipif(not REFERENCE.is_file(), reason=f"reference checkpoint {REFERENCE} is absent")
@pytest.mark.parametrize("seed,yaw", [(0, 0.5), (1, -0.3)])
def test_best_grasp_in_a_loose_region_around_a_box_on_a_plane_falls_on_the_box(seed, yaw):
    frame, box = synthetic_box_scene(seed, yaw=yaw)
    maps = GraspNetwork.load(REFERENCE).predict(frame)
    vs, us = np.nonzero(box)
    region = np.zeros_like(box)
    region[vs.min() - 30:vs.max() + 30, us.min() - 30:us.max() + 30] = True  # a box prompt, not the object
    best = select_grasps(maps, region, k=3)[0]
    assert box[int(best.center[1]), int(best.center[0])]
    assert best.quality > 0.3

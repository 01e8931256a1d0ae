"""The randomised world: a stereo depth sensor's faults, seeded looks, light and camera poses the executive knows."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hardware.sim import SimWorkcell
from hardware.sim.depth_sensor import StereoDepthModel
from hardware.sim.randomised import FOV_RANGE_DEG, HEIGHT_RANGE_M, MAX_TILT_DEG, WorldVariation, texture_image

F_PX = 600.0
GREY = np.full((120, 200, 3), 128, np.uint8)


def test_depth_noise_grows_with_the_square_of_distance_and_is_quantised_to_millimetres():
    model = StereoDepthModel(flying_pixel_probability=0.0)
    rng = np.random.default_rng(0)
    near = model.apply(np.full((120, 200), 0.5, np.float32), GREY, F_PX, rng)
    far = model.apply(np.full((120, 200), 1.0, np.float32), GREY, F_PX, rng)
    ratio = np.std(far - 1.0) / np.std(near - 0.5)
    assert 3.0 < ratio < 5.0  # z^2: four times the spread at twice the distance
    expected = 1.0 ** 2 * model.subpixel / (F_PX * model.baseline_m)  # 2.7 mm RMS at 1 m
    assert np.std(far - 1.0) == pytest.approx(expected, rel=0.2)
    assert np.allclose(far * 1000.0, np.round(far * 1000.0), atol=1e-3)  # 1 mm steps, as a 16UC1 image


def test_an_invalid_band_left_of_a_foreground_object_as_wide_as_the_stereo_geometry_says():
    depth = np.full((120, 200), 1.0, np.float32)
    depth[40:80, 100:150] = 0.7
    out = StereoDepthModel(flying_pixel_probability=0.0, subpixel=0.0).apply(depth, GREY, F_PX, np.random.default_rng(1))
    band = round(F_PX * 0.05 * (1 / 0.7 - 1 / 1.0))  # 13 px
    row = out[60]
    assert np.all(row[100 - band:100] == 0.0) and row[100 - band - 1] > 0.0  # exactly the band, left of the object
    assert np.all(row[100:150] > 0.0) and np.all(row[150:] > 0.0)  # nothing lost on its right side
    assert np.all(out[20] > 0.0)  # rows without the object keep every reading


def test_dark_surfaces_lose_their_reading_and_edges_get_flying_pixels():
    depth = np.full((120, 200), 1.0, np.float32)
    depth[:, 100:150] = 0.6
    rgb = GREY.copy()
    rgb[:60] = 10  # a black surface on the top half
    out = StereoDepthModel(subpixel=0.0).apply(depth, rgb, F_PX, np.random.default_rng(2))
    dark_lost = np.mean(out[:60, :80] == 0.0)
    assert 0.6 < dark_lost < 0.8 and np.all(out[60:, :80] > 0.0)
    edge = out[60:, 149]  # the object's right edge (its left edge lies in the invalid band)
    flying = (edge > 0.6 + 0.005) & (edge < 1.0 - 0.005)
    assert 0.1 < np.mean(flying) < 0.5  # about flying_pixel_probability of them, between the two depths
    assert np.all((out[60:, 110:140] > 0.59) & (out[60:, 110:140] < 0.61))  # inside the object: its own depth


def test_a_variation_is_reproducible_and_within_the_issue_ranges():
    assert WorldVariation.draw(5) == WorldVariation.draw(5)
    assert WorldVariation.draw(5) != WorldVariation.draw(6)
    hues, textures = set(), set()
    for seed in range(200):
        v = WorldVariation.draw(seed)
        position, target = np.array(v.camera.position), np.array(v.camera.look_at)
        height = position[2] - target[2]
        tilt = math.degrees(math.atan2(np.linalg.norm(position[:2] - target[:2]), height))
        assert HEIGHT_RANGE_M[0] <= height <= HEIGHT_RANGE_M[1] and tilt <= MAX_TILT_DEG + 1e-9
        assert FOV_RANGE_DEG[0] <= v.camera.vertical_fov_deg <= FOV_RANGE_DEG[1]
        for look in v.object_looks:
            r, g, b = look.rgb
            hues.add(int(np.degrees(math.atan2(math.sqrt(3) * (g - b), 2 * r - g - b)) // 30))
            textures.add(look.texture)
    assert len(hues) == 12  # every 30-degree hue sector
    assert textures == {"plain", "stripes", "spots", "label"}


def test_textures_carry_both_colours():
    v = WorldVariation.draw(3)
    for look in v.object_looks:
        if look.texture != "plain":
            image = texture_image(look)
            colours = {tuple(c) for c in image.reshape(-1, 3)}
            assert tuple(np.uint8(np.array(look.rgb) * 255)) in colours and len(colours) >= 2


def test_the_workcell_in_a_variation_looks_different_and_its_camera_pose_is_the_one_frames_carry():
    plain = SimWorkcell("cluttered", seed=4, camera_size=(320, 240))
    varied = SimWorkcell("cluttered", seed=4, camera_size=(320, 240), variation=WorldVariation.draw(4))
    try:
        # the same objects in the same places
        for a, b in zip(plain.objects, varied.objects):
            assert np.allclose(plain.object_pose(a)[:3, 3], varied.object_pose(b)[:3, 3], atol=1e-3)
        frame = varied.camera.capture()
        assert not np.allclose(frame.T_base_camera, plain.camera.capture().T_base_camera)
        # The frame's K and T_base_camera project an object's centre onto that object in the image.
        seg = varied.segmentation()
        hits = 0
        for obj in varied.objects:
            centre = varied.object_pose(obj)[:3, 3]
            p = np.linalg.inv(frame.T_base_camera) @ np.append(centre, 1.0)
            u, v = (frame.K @ (p[:3] / p[2]))[:2]
            if 0 <= u < 320 and 0 <= v < 240:
                window = seg[max(0, int(v) - 3): int(v) + 4, max(0, int(u) - 3): int(u) + 4]
                hits += bool((window == obj.id).any())
        assert hits >= len(varied.objects) - 1  # one may be hidden under another
        # the objects' colours changed
        plain_rgb, varied_rgb = plain.camera.render()[0], varied.camera.render()[0]
        plain_colours = [plain_rgb[plain.segmentation() == o.id].mean(0) for o in plain.objects if (plain.segmentation() == o.id).any()]
        varied_colours = [varied_rgb[seg == o.id].mean(0) for o in varied.objects if (seg == o.id).any()]
        assert np.mean([np.abs(a - b).sum() for a, b in zip(plain_colours, varied_colours)]) > 40
        # a real sensor's depth: holes exist, valid depth is quantised
        depth = frame.depth
        assert 0.0 < np.mean(depth == 0.0) < 0.3
        assert np.allclose(depth[depth > 0] * 1000.0, np.round(depth[depth > 0] * 1000.0), atol=1e-2)
    finally:
        plain.close()
        varied.close()

"""Clicks on containers (a mug, a bowl, an open box) give the whole object, floor, walls and rim, with the floor
marked as the container's inside; a tape keeps its hole, a solid object has no inside."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from hardware.sim import ObjectSpec, SceneSpec, SimWorkcell
from perception.segmentation import PointPrompt, segment

SCENE = SceneSpec("containers", 0, (
    ObjectSpec("mug", (-0.12, -0.38, None)),
    ObjectSpec("bowl", (0.02, -0.38, None)),
    ObjectSpec("open_box", (0.12, -0.52, None)),
    ObjectSpec("tape", (-0.08, -0.54, None)),
    ObjectSpec("mango", (0.0, -0.62, None)),
))


@pytest.fixture(scope="module")
def view():
    with SimWorkcell(SCENE, seed=3, depth_noise=True) as cell:
        frame = cell.camera.capture()
        ids = cell.segmentation()
        poses = [cell.object_pose(o) for o in cell.objects]
    return frame, ids, poses


def pixel(frame, point) -> tuple[float, float]:
    p = np.linalg.inv(frame.T_base_camera) @ np.append(point, 1.0)
    u, v = (frame.K @ (p[:3] / p[2]))[:2]
    return float(u), float(v)


def iou(mask, truth) -> float:
    return np.count_nonzero(mask & truth) / np.count_nonzero(mask | truth)


@pytest.mark.parametrize("k, name", [(0, "mug"), (1, "bowl"), (2, "open_box")])
def test_a_click_on_a_containers_floor_or_rim_gives_the_whole_container(view, k, name):
    frame, ids, poses = view
    truth = ids == k
    floor = pixel(frame, poses[k][:3, 3] * np.array([1, 1, 0]) + np.array([0, 0, 0.01]))  # the middle of its inside
    assert truth[int(floor[1]), int(floor[0])], "the click lands on the container"
    mask = segment(frame, PointPrompt(*floor)).mask
    assert iou(mask, truth) >= 0.85, name
    rows, cols = np.nonzero(truth)
    far = np.argmax(np.hypot(cols - floor[0], rows - floor[1]))  # the outermost visible pixel: the rim
    rim = segment(frame, PointPrompt(float(cols[far]), float(rows[far]))).mask
    assert iou(rim, truth) >= 0.85, name


def test_a_tape_keeps_its_hole(view):
    frame, ids, poses = view
    truth = ids == 3
    centre = pixel(frame, poses[3][:3, 3] * np.array([1, 1, 0]))
    assert not truth[int(centre[1]), int(centre[0])]  # its inside shows the table
    rows, cols = np.nonzero(truth)
    mask = segment(frame, PointPrompt(float(cols[0]), float(rows[0]))).mask
    assert iou(mask, truth) >= 0.8
    assert not mask[int(centre[1]), int(centre[0])]


@pytest.mark.parametrize("k, name", [(0, "mug"), (1, "bowl"), (2, "open_box")])
def test_a_containers_mask_marks_its_floor_as_inside_and_its_rim_not(view, k, name):
    frame, ids, poses = view
    floor = pixel(frame, poses[k][:3, 3] * np.array([1, 1, 0]) + np.array([0, 0, 0.01]))
    target = segment(frame, PointPrompt(*floor))
    assert target.inside is not None, name
    assert not np.any(target.inside & ~target.mask), "the inside is part of the mask"
    assert target.inside[int(floor[1]), int(floor[0])], name
    rows, cols = np.nonzero(ids == k)
    far = np.argmax(np.hypot(cols - floor[0], rows - floor[1]))
    assert not target.inside[rows[far], cols[far]], "the outermost pixel is the rim, not the inside"


@pytest.mark.parametrize("k", [3, 4])
def test_a_tape_and_a_solid_object_have_no_inside(view, k):
    frame, ids, _ = view
    interior = cv2.distanceTransform((ids == k).astype(np.uint8), cv2.DIST_L2, 3)
    row, col = np.unravel_index(int(np.argmax(interior)), interior.shape)
    target = segment(frame, PointPrompt(float(col), float(row)))
    assert np.count_nonzero(target.mask & (ids == k)) >= 0.8 * np.count_nonzero(ids == k)
    assert target.inside is None

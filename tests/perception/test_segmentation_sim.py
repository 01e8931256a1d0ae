"""Promptable segmentation on fixed rendered scenes of the simulated workcell (pybullet DIRECT, seeded)."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from perception.errors import PerceptionError
from perception.segmentation import BoxPrompt, PointPrompt, Segmenter, segment

sim = pytest.importorskip("hardware.sim")

MIN_PIXELS = 400  # objects hidden almost entirely are left out


def render(scene: str, seed: int):
    with sim.SimWorkcell(scene=scene, seed=seed, depth_noise=True) as cell:
        return cell.robot.camera.capture(), cell.segmentation(), [o.id for o in cell.objects]


@pytest.fixture(scope="module", params=[("cluttered", 3), ("stacked", 3)], ids=lambda p: f"{p[0]}-{p[1]}")
def scene(request):
    return render(*request.param)


def interior_click(truth: np.ndarray) -> PointPrompt:
    distance = cv2.distanceTransform(np.pad(truth, 1).astype(np.uint8), cv2.DIST_L2, 3)[1:-1, 1:-1]
    v, u = np.unravel_index(int(np.argmax(distance)), distance.shape)
    return PointPrompt(float(u), float(v))


def visible_box(truth: np.ndarray) -> BoxPrompt:
    v, u = np.nonzero(truth)
    return BoxPrompt(float(u.min()), float(v.min()), float(u.max() + 1), float(v.max() + 1))


def iou(mask, truth) -> float:
    return np.count_nonzero(mask & truth) / np.count_nonzero(mask | truth)


def visible_objects(ids, object_ids):
    return [k for k in object_ids if np.count_nonzero(ids == k) >= MIN_PIXELS]


def test_point_prompts_give_each_object(scene):
    frame, ids, object_ids = scene
    objects = visible_objects(ids, object_ids)
    assert len(objects) >= 2
    for k in objects:
        truth = ids == k
        assert iou(segment(frame, interior_click(truth)).mask, truth) >= 0.8, f"object {k}"


def test_masks_stay_off_the_table(scene):
    # The working resolution blurs the outline by a camera pixel or two; the camera-resolution trim
    # drops what of that lies on the table (before it, about 4 % of each mask was table).
    frame, ids, object_ids = scene
    for k in visible_objects(ids, object_ids):
        mask = segment(frame, interior_click(ids == k)).mask
        assert np.count_nonzero(mask & (ids < 0)) <= 0.01 * np.count_nonzero(mask), f"object {k}"


def test_box_prompts_give_each_object(scene):
    frame, ids, object_ids = scene
    for k in visible_objects(ids, object_ids):
        truth = ids == k
        result = segment(frame, visible_box(truth))
        assert result.prompt == "box"
        assert iou(result.mask, truth) >= 0.8, f"object {k}"


@pytest.mark.parametrize("category, seed", [("banana", 904004), ("tape", 907108)])
def test_click_leaves_out_a_look_alike_lying_beside(category, seed):
    # Two bananas a few millimetres apart, two tapes (whole rings) likewise (cluttered scenes of the
    # evaluation's kind, off its seeds): the mask of a click once took both, and the grasp went to the other.
    spec = sim.build_scene_spec("cluttered", seed, category=category)
    with sim.SimWorkcell(scene=spec, seed=seed, depth_noise=True) as cell:
        frame, ids = cell.robot.camera.capture(), cell.segmentation()
        look_alikes = [o.id for o in cell.objects if o.category == category]
    assert len(visible_objects(ids, look_alikes)) >= 2
    for k in visible_objects(ids, look_alikes):
        mask = segment(frame, interior_click(ids == k)).mask
        assert iou(mask, ids == k) >= 0.8, f"{category} {k}"
        for other in set(look_alikes) - {k}:
            assert np.count_nonzero(mask & (ids == other)) < 0.05 * np.count_nonzero(ids == other), f"{category} {k}"


def test_table_click_on_rendered_scene(scene):
    frame, ids, _ = scene
    objects = ids >= 0
    far = cv2.distanceTransform((~objects).astype(np.uint8), cv2.DIST_L2, 3)
    far[:, : frame.width // 4] = 0  # stay near the workspace, away from the image border and the arm
    far[:, 3 * frame.width // 4 :] = 0
    v, u = np.unravel_index(int(np.argmax(far)), far.shape)
    with pytest.raises(PerceptionError) as err:
        segment(frame, PointPrompt(float(u), float(v)))
    assert err.value.reason == "no_object_at_point"


def test_segment_everything_gives_each_object_once(scene):
    # Category mode's shape search classifies these masks: each object must be one of them, whole, and no
    # pixel may go to two of them.
    frame, ids, object_ids = scene
    masks = [m.mask for m in Segmenter().objects(frame)]
    for k in visible_objects(ids, object_ids):
        truth = ids == k
        assert max(iou(m, truth) for m in masks) >= 0.8, f"object {k}"
    overlap = np.sum([m.astype(int) for m in masks], axis=0)
    assert np.count_nonzero(overlap > 1) <= 0.01 * np.count_nonzero(overlap)
    assert len(masks) <= len(object_ids) + 2  # at most a sliver or two beside the objects


def test_segment_everything_on_a_bare_table_finds_nothing():
    with sim.SimWorkcell(scene=sim.SceneSpec(name="empty", seed=0, objects=()), seed=0, depth_noise=True) as cell:
        frame = cell.robot.camera.capture()
    assert Segmenter().objects(frame) == []


def test_segment_everything_takes_a_ring_thinner_than_a_seed(monkeypatch):
    # A tape far from the camera (randomised world, stacked scene 6008, one of the tuning seeds): its ring
    # is narrower than MIN_OBJECT_RADIUS working pixels, so no seed of the first pass lies on it.
    from hardware.sim.randomised import world_scene
    from perception.segmentation import segmenter

    spec, variation = world_scene("randomised", "stacked", 6008)
    with sim.SimWorkcell(scene=spec, seed=6008, variation=variation) as cell:
        frame, ids = cell.robot.camera.capture(), cell.segmentation()
        tape = next(o.id for o in cell.objects if o.category == "tape")
    truth = ids == tape
    scale = Segmenter().params.scale
    ring = cv2.distanceTransform(np.pad(truth[::scale, ::scale], 1).astype(np.uint8), cv2.DIST_L2, 3)
    assert ring.max() < segmenter.MIN_OBJECT_RADIUS
    masks = [m.mask for m in Segmenter().objects(frame)]
    taken = max(masks, key=lambda m: iou(m, truth))
    assert iou(taken, truth) >= 0.8
    others = np.any([m for m in masks if m is not taken], axis=0)
    assert np.count_nonzero(taken & others) <= 0.1 * np.count_nonzero(taken)
    monkeypatch.setattr(segmenter, "MIN_THIN_OBJECT_AREA", truth.size)  # the first pass alone
    assert max(iou(m.mask, truth) for m in Segmenter().objects(frame)) < 0.5

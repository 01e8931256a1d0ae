"""The shipped detector weights on a fixed rendered scene that is not in the training set."""
import numpy as np
import pytest
import torch

from perception.detector import CATEGORIES, DEFAULT_WEIGHTS, Detector, box_iou, find_category
from perception.detector_data import boxes_from_segmentation
from perception.errors import PerceptionError

torch.set_num_threads(1)
pytestmark = pytest.mark.skipif(not DEFAULT_WEIGHTS.is_file(), reason="shipped detector weights not trained yet")
SCENES = [("cluttered", 424242), ("stacked", 424243)]  # training images use seeds 0..1001


@pytest.fixture(scope="module")
def detector():
    return Detector.load()


@pytest.fixture(scope="module", params=SCENES, ids=[s for s, _ in SCENES])
def scene(request):
    from hardware.sim import SimWorkcell

    name, seed = request.param
    with SimWorkcell(scene=name, seed=seed, depth_noise=False) as cell:
        frame = cell.robot.camera.capture()
        boxes, labels = boxes_from_segmentation(cell.segmentation(), cell.objects, min_pixels=400)
        categories_present = {o.category for o in cell.objects}
    return frame, np.array(boxes), [CATEGORIES[k] for k in labels], categories_present


def test_detector_finds_the_objects_of_a_rendered_scene(detector, scene):
    frame, gt_boxes, gt_categories, present = scene
    detections = detector.detect(frame)
    assert gt_categories, "the fixed scene should hold category objects"
    for box, category in zip(gt_boxes, gt_categories):
        same_class = [d for d in detections if d.category == category]
        best = max((box_iou(box[None], np.array([d.box]))[0, 0] for d in same_class), default=0.0)
        assert best >= 0.5, f"{category} at {box.round().tolist()} not found; detections: {detections}"
    wrong = [d for d in detections if d.confidence > 0.5 and d.category not in present]
    assert not wrong, f"confident detections of categories not in the scene: {wrong}"


def test_category_mode_box_and_target_not_found(detector, scene):
    frame, gt_boxes, gt_categories, present = scene
    detections = detector.detect(frame)
    target = gt_categories[0]
    chosen = find_category(detections, target)
    assert chosen.category == target
    assert max(box_iou(np.array([chosen.box]), gt_boxes[[c == target for c in gt_categories]])[0]) >= 0.5
    absent = next(c for c in CATEGORIES if c not in present)
    with pytest.raises(PerceptionError) as err:
        find_category(detections, absent)
    assert err.value.reason == "target_not_found"

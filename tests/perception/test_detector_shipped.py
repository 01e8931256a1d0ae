"""The shipped detector weights on a fixed rendered scene that is not in the training set."""
import numpy as np
import pytest
import torch

from perception.detector import CATEGORIES, DEFAULT_WEIGHTS, Detector, box_iou, find_category, flatten_outputs, load_network
from perception.training.detector_data import boxes_from_segmentation
from perception.errors import PerceptionError

torch.set_num_threads(1)
pytestmark = pytest.mark.skipif(not DEFAULT_WEIGHTS.is_file(), reason="shipped detector weights not trained yet")
SCENES = [("cluttered", 424242), ("stacked", 424243)]  # training images use seeds 0..1001 and 300000..300999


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
    target = gt_categories[0]
    chosen = detector.find(frame, target)
    assert chosen == find_category(detector.detect(frame), target)  # a confident detection is taken as it is
    assert max(box_iou(np.array([chosen.box]), gt_boxes[[c == target for c in gt_categories]])[0]) >= 0.5
    absent = next(c for c in CATEGORIES if c not in present)
    with pytest.raises(PerceptionError) as err:
        detector.find(frame, absent)  # nor does the search below the detection threshold find it
    assert err.value.reason == "target_not_found"


def test_find_takes_a_target_on_another_object_that_no_cell_is_sure_of(detector):
    # A horse lying on another object, off the training and evaluation seeds: no detection of it clears
    # the detection threshold, but asked for by name it is found, and in the right place.
    from hardware.sim import SimWorkcell, build_scene_spec

    spec = build_scene_spec("stacked", 950012, category="horse")
    with SimWorkcell(scene=spec, seed=950012, depth_noise=False) as cell:
        frame = cell.robot.camera.capture()
        pixels = cell.visible_pixels(cell.objects[spec.target])
    with pytest.raises(PerceptionError):
        find_category(detector.detect(frame), "horse")
    horse = detector.find(frame, "horse")
    assert horse.category == "horse" and detector.search_threshold <= horse.confidence < detector.conf_threshold
    target_box = np.array([[*pixels.min(axis=0), *(pixels.max(axis=0) + 1)]], dtype=float)
    assert box_iou(np.array([horse.box]), target_box)[0, 0] >= 0.5


@pytest.mark.parametrize("seed, category", [(950047, "crocodile"), (950055, "dinosaur")])
def test_box_prompt_with_the_cells_votes_takes_the_named_object_not_its_support(detector, seed, category):
    # A crocodile (950047) and a dinosaur (950055) lying on boxes, off the training and evaluation seeds: the
    # detector's box of it fits the object underneath better, which the box alone segments; the cells'
    # votes take the animal.
    from hardware.sim import SimWorkcell, build_scene_spec
    from perception.segmentation import BoxPrompt, segment

    spec = build_scene_spec("stacked", seed, category=category)
    with SimWorkcell(scene=spec, seed=seed, depth_noise=False) as cell:
        frame = cell.robot.camera.capture()
        target = cell.segmentation() == cell.objects[spec.target].id

    def iou(mask):
        return np.count_nonzero(mask & target) / np.count_nonzero(mask | target)

    found = detector.find(frame, category)
    assert iou(segment(frame, BoxPrompt(*found.box)).mask) < 0.2
    assert iou(segment(frame, BoxPrompt(*found.box, votes=found.votes)).mask) >= 0.8


def test_the_folded_network_gives_the_trained_networks_outputs(detector):
    trained, _ = load_network(DEFAULT_WEIGHTS)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in detector.model.modules())
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in trained.modules())  # the fold works on a copy
    x = torch.rand(2, len(detector.channels), detector.input_size[1], detector.input_size[0])
    with torch.no_grad():
        for folded, unfolded in zip(flatten_outputs(detector.model(x)), flatten_outputs(trained(x))):
            torch.testing.assert_close(folded, unfolded, atol=1e-4, rtol=1e-4)

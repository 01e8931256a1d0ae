"""Detector building blocks on hand-made boxes: IoU, NMS, decoding, weights round trip, category lookup."""
import json

import numpy as np
import pytest
import torch

from hardware.types import RGBDFrame
from perception.detector import (
    CATEGORIES,
    Detection,
    Detector,
    DetectorConfig,
    DetectorNet,
    box_iou,
    decode,
    find_category,
    flatten_outputs,
    letterbox,
    load_network,
    nms,
    save_weights,
)
from perception.errors import PerceptionError

torch.set_num_threads(1)


def test_box_iou_of_hand_made_boxes():
    a = np.array([[0, 0, 10, 10]])
    b = np.array([[0, 0, 10, 10], [5, 0, 15, 10], [20, 20, 30, 30], [0, 0, 5, 5]])
    np.testing.assert_allclose(box_iou(a, b)[0], [1.0, 50 / 150, 0.0, 0.25])


def test_nms_suppresses_overlaps_and_keeps_separate_boxes():
    boxes = np.array([[0, 0, 10, 10], [1, 0, 11, 10], [20, 20, 30, 30], [0, 0, 10, 10.5]])
    scores = np.array([0.9, 0.95, 0.5, 0.3])
    keep = nms(boxes, scores, iou_threshold=0.5)
    assert keep.tolist() == [1, 2]


def test_decode_is_classwise_and_thresholded():
    # Two overlapping cells of different classes both survive; a duplicate of the
    # same class is suppressed; a low-score cell is dropped.
    boxes = np.array([[0, 0, 10, 10], [1, 1, 10, 10], [0, 0, 10, 10], [50, 50, 60, 60]], dtype=np.float32)
    probs = np.zeros((4, 3), dtype=np.float32)
    probs[0, 0] = 0.9
    probs[1, 0] = 0.8
    probs[2, 2] = 0.7
    probs[3, 1] = 0.1
    out_boxes, scores, classes = decode(boxes, probs, conf_threshold=0.25, iou_threshold=0.5)
    assert classes.tolist() == [0, 2]
    np.testing.assert_allclose(scores, [0.9, 0.7])
    np.testing.assert_allclose(out_boxes, boxes[[0, 2]])


def test_flatten_outputs_places_boxes_around_cell_centres():
    raw = torch.zeros(1, 4, 2, 2)  # softplus(0) * stride 8 = 5.545 px on each side
    cls = torch.zeros(1, 3, 2, 2)
    boxes, logits, points = flatten_outputs([(raw, cls)])
    d = float(torch.nn.functional.softplus(torch.tensor(0.0))) * 8
    assert points[3].tolist() == [12.0, 12.0]
    np.testing.assert_allclose(boxes[0, 3].numpy(), [12 - d, 12 - d, 12 + d, 12 + d], rtol=1e-6)
    assert logits.shape == (1, 4, 3)


def test_letterbox_keeps_aspect_and_pads():
    img = np.zeros((480, 640, 3), dtype=np.uint8)
    out, scale = letterbox(img, (320, 256))
    assert out.shape == (256, 320, 3) and scale == 0.5
    assert (out[240:] == 114).all() and (out[:240] == 0).all()


def _tiny_detector(tmp_path):
    config = DetectorConfig(widths=(8, 8, 16, 16, 16), head_width=8, input_size=(96, 64))
    model = DetectorNet(config)
    path = tmp_path / "det.pt"
    meta = {"classes": list(CATEGORIES), "input_size": [96, 64], "architecture": {"widths": list(config.widths), "head_width": 8}}
    save_weights(model, path, meta)
    return model, path


def test_weights_round_trip_and_detect_returns_camera_pixels(tmp_path):
    model, path = _tiny_detector(tmp_path)
    detector = Detector.load(path)
    detector.conf_threshold = 0.0  # untrained: accept everything to exercise the mapping
    rgb = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    frame = RGBDFrame(rgb, np.ones((480, 640), np.float32), np.eye(3), np.eye(4), 0.0)
    detections = detector.detect(frame)
    assert detections and all(isinstance(d, Detection) for d in detections)
    for d in detections:
        u0, v0, u1, v1 = d.box
        assert 0 <= u0 <= u1 <= 640 and 0 <= v0 <= v1 <= 480
        assert d.category in CATEGORIES
    reloaded, _ = load_network(path)
    x = torch.rand(1, 3, 64, 96)
    model.eval()
    torch.testing.assert_close(reloaded(x)[0][1], model(x)[0][1])


def test_missing_or_mismatched_weights_name_the_file(tmp_path):
    with pytest.raises(PerceptionError, match="nowhere.pt") as err:
        Detector.load(tmp_path / "nowhere.pt")
    assert err.value.reason == "missing_weights"
    _, path = _tiny_detector(tmp_path)
    meta = json.loads(path.with_suffix(".json").read_text())
    meta["classes"] = meta["classes"][:5]
    path.with_suffix(".json").write_text(json.dumps(meta))
    with pytest.raises(PerceptionError, match="det") as err:
        Detector.load(path)
    assert err.value.reason == "bad_weights"
    path.write_bytes(b"not a torch file")
    with pytest.raises(PerceptionError, match="det.pt") as err:
        Detector.load(path)
    assert err.value.reason == "bad_weights"


def test_find_category_takes_the_highest_confidence_box():
    detections = [
        Detection((0, 0, 10, 10), "banana", 0.6),
        Detection((20, 0, 30, 10), "banana", 0.9),
        Detection((40, 0, 50, 10), "lemon", 0.95),
    ]
    assert find_category(detections, "banana").box == (20, 0, 30, 10)
    assert find_category(detections, " Lemon ").category == "lemon"


def test_unknown_category_lists_the_known_ones():
    with pytest.raises(PerceptionError) as err:
        find_category([], "giraffe")
    assert err.value.reason == "unknown_category"
    assert "known categories: " + ", ".join(CATEGORIES) in str(err.value)


def test_known_category_not_in_view_is_target_not_found():
    with pytest.raises(PerceptionError) as err:
        find_category([Detection((0, 0, 10, 10), "banana", 0.9)], "horse")
    assert err.value.reason == "target_not_found"
    assert "banana" in str(err.value)


class _FixedCells(Detector):
    """A detector whose network output is given: cells' boxes (letterbox pixels) and class probabilities;
    each cell's centre is its box's."""

    def __init__(self, boxes, probabilities):
        super().__init__(torch.nn.Identity(), CATEGORIES, (640, 480))
        boxes = np.asarray(boxes, np.float32)
        centres = (boxes[:, :2] + boxes[:, 2:]) / 2
        self._fixed = (boxes, np.asarray(probabilities, np.float32), centres, 1.0)

    def _cells(self, frame):
        return self._fixed


def _probabilities(**scores):
    row = np.zeros(len(CATEGORIES))
    for name, score in scores.items():
        row[CATEGORIES.index(name)] = score
    return row


def test_find_looks_for_a_named_category_below_the_detection_threshold():
    frame = RGBDFrame(np.zeros((480, 640, 3), np.uint8), np.ones((480, 640), np.float32), np.eye(3), np.eye(4), 0.0)
    # A horse lying on a box: its cell is surer of the box; a second cell holds a faint horse elsewhere.
    detector = _FixedCells(
        [(100, 100, 200, 180), (400, 300, 460, 350)],
        [_probabilities(box=0.6, horse=0.15), _probabilities(horse=0.05)],
    )
    assert [d.category for d in detector.detect(frame)] == ["box"]
    assert detector.find(frame, "box") == Detection((100, 100, 200, 180), "box", pytest.approx(0.6))
    horse = detector.find(frame, " Horse ")
    assert (horse.box, horse.category, round(horse.confidence, 2)) == ((100, 100, 200, 180), "horse", 0.15)
    detector.search_threshold = 0.2  # the horse's best score no longer counts
    with pytest.raises(PerceptionError) as err:
        detector.find(frame, "horse")
    assert err.value.reason == "target_not_found"
    with pytest.raises(PerceptionError) as err:
        detector.find(frame, "giraffe")
    assert err.value.reason == "unknown_category"


def test_find_returns_every_cells_vote_for_the_category():
    frame = RGBDFrame(np.zeros((480, 640, 3), np.uint8), np.ones((480, 640), np.float32), np.eye(3), np.eye(4), 0.0)
    # A horse on a box, a faint horse, and a cell sure of no class at all.
    detector = _FixedCells(
        [(100, 100, 200, 180), (400, 300, 460, 350), (500, 20, 560, 60)],
        [_probabilities(box=0.6, horse=0.15), _probabilities(horse=0.05), _probabilities(horse=0.001, lemon=0.001)],
    )
    # Each votes at its centre with its share of the horse against its likeliest other class: the first is
    # surer of the box, the second of nothing else, the third votes near 0.
    np.testing.assert_allclose(
        detector.find(frame, "horse").votes,
        [[150, 140, 0.15 / 0.76], [430, 325, 0.05 / 0.06], [530, 40, 0.001 / 0.012]], rtol=1e-5,
    )

"""Detector training pieces: mAP on hand-made boxes, task-aligned assignment, a short training run with resume."""
import json

import numpy as np
import pytest
import torch

from perception.detector import CATEGORIES, DetectorConfig, DetectorNet
from perception.training.detector_training import (
    TrainConfig,
    average_precision,
    augment,
    recolour,
    combine_datasets,
    load_dataset,
    match_detections,
    mean_average_precision,
    task_aligned_assign,
    train,
)
from perception.errors import PerceptionError
from synthetic_detection import write_synthetic_dataset

torch.set_num_threads(1)
TINY = DetectorConfig(widths=(8, 8, 16, 16, 16), head_width=8, input_size=(160, 128))


def test_average_precision_of_a_hand_made_ranking():
    # 2 ground truths; detections TP (0.9), FP (0.8), TP (0.7):
    # precision envelope 1 up to recall 0.5, then 2/3 up to recall 1.
    tp = np.array([[True], [False], [True]])
    ap = average_precision(tp, np.array([0.9, 0.8, 0.7]), num_gt=2)
    assert ap[0] == pytest.approx(0.5 * 1.0 + 0.5 * 2 / 3)
    assert np.isnan(average_precision(np.zeros((0, 1), bool), np.zeros(0), 0)[0])


def test_matching_uses_each_ground_truth_once_and_respects_class_and_threshold():
    gt = np.array([[0, 0, 10, 10], [20, 0, 30, 10]])
    pred = np.array([[0, 0, 10, 10], [0, 0, 10, 10], [20, 0, 30, 12], [20, 0, 30, 10]])
    tp = match_detections(pred, np.array([0.9, 0.8, 0.7, 0.6]), np.array([0, 0, 0, 1]), gt, np.array([0, 0]), thresholds=[0.5, 0.9])
    # duplicate of gt 0 is a FP; box 2 overlaps gt 1 with IoU 100/120 (TP at 0.5, not at 0.9); box 3 has the wrong class
    assert tp.tolist() == [[True, True], [False, False], [True, False], [False, False]]


def test_map_is_one_for_perfect_predictions_and_drops_with_a_miss():
    gt = [(np.array([[0, 0, 10, 10], [20, 20, 40, 40]], float), np.array([0, 3]))]
    perfect = [(gt[0][0], np.array([0.9, 0.8]), gt[0][1])]
    result = mean_average_precision(perfect, gt, CATEGORIES)
    assert result["mAP50"] == pytest.approx(1.0) and result["mAP50-95"] == pytest.approx(1.0)
    assert np.isnan(result["per_class"]["turtle"]["AP50"])  # no instances: not part of the mean
    missing = [(gt[0][0][:1], np.array([0.9]), gt[0][1][:1])]
    assert mean_average_precision(missing, gt, CATEGORIES)["mAP50"] == pytest.approx(0.5)


def test_assignment_picks_cells_inside_the_box_of_its_class():
    points = torch.tensor([[4.0, 4.0], [12.0, 4.0], [4.0, 12.0], [12.0, 12.0], [28.0, 28.0]])
    pred = torch.tensor([[0.0, 0.0, 16.0, 16.0]] * 4 + [[24.0, 24.0, 32.0, 32.0]])[None]
    scores = torch.full((1, 5, 3), 0.5)
    gt_boxes = torch.tensor([[[0.0, 0.0, 16.0, 16.0]]])
    target_boxes, target_scores, fg = task_aligned_assign(scores, pred, points, gt_boxes, torch.tensor([[2]]), torch.tensor([[True]]), topk=2)
    assert fg[0].tolist().count(True) == 2 and not fg[0, 4]
    assert torch.all(target_scores[0, fg[0], 2] > 0.99) and torch.all(target_scores[0, :, :2] == 0)
    assert torch.equal(target_boxes[0, fg[0]], gt_boxes[0].expand(2, 4))


def test_augment_keeps_boxes_on_their_objects():
    rng = np.random.default_rng(3)
    img = np.zeros((64, 96, 3), np.uint8)
    img[10:30, 20:50] = 255
    box = np.array([[20, 10, 50, 30]], np.float32)
    for _ in range(10):
        out, boxes, labels = augment(img, box, np.array([4]), rng)
        if len(boxes):
            u0, v0, u1, v1 = boxes[0].round().astype(int)
            assert out[v0 + 2 : v1 - 2, u0 + 2 : u1 - 2].min() > 150  # value jitter is at most -30 %
            assert labels.tolist() == [4]


def test_recolouring_turns_hues_anywhere_and_keeps_grey_grey():
    import cv2

    img = np.zeros((32, 48, 3), np.uint8)
    img[:, :24] = (230, 200, 20)  # a saturated yellow (banana)
    img[:, 24:] = (128, 128, 128)  # the table
    rng = np.random.default_rng(0)
    hues, grey_images = [], 0
    for _ in range(400):
        out = recolour(img, rng)
        assert np.abs(out[:, 24:].astype(int) - out[:, 24:].mean(axis=2, keepdims=True)).max() <= 2  # grey stays grey
        if np.ptp(out[:, :24].astype(int), axis=2).max() <= 2:
            grey_images += 1
            continue
        hues.append(int(cv2.cvtColor(out[:1, :1], cv2.COLOR_RGB2HSV)[0, 0, 0]))
    kept = np.mean([abs(h - 26) <= 4 for h in hues])  # yellow is hue 26 of OpenCV's 180
    assert 0.4 < kept < 0.65  # half the images keep their hue (YOLO's small jitter), half are turned
    assert np.histogram(hues, bins=6, range=(0, 180))[0].min() >= 15  # turned ones cover the whole wheel
    assert 15 <= grey_images <= 70  # about 10 % without colour


def test_short_training_improves_and_resumes(tmp_path):
    folder = write_synthetic_dataset(tmp_path / "data", 24, size=(160, 120))
    data = load_dataset(folder, TINY.input_size)
    assert data.images[0].shape == (128, 160, 3)
    model = DetectorNet(TINY)
    ckpt = tmp_path / "ckpt.pt"
    log = tmp_path / "log.jsonl"
    config = TrainConfig(epochs=4, batch_size=4, lr=5e-3, threads=1)
    _, history = train(model, data, config, checkpoint=ckpt, log=lambda s: None, log_file=log)
    assert history[-1]["loss"] < history[0]["loss"]
    _, resumed = train(DetectorNet(TINY), data, TrainConfig(epochs=5, batch_size=4, lr=5e-3, threads=1), checkpoint=ckpt, resume=True, log=lambda s: None, log_file=log)
    assert [h["epoch"] for h in resumed] == [1, 2, 3, 4, 5]
    assert [json.loads(line)["epoch"] for line in log.read_text().splitlines()] == [1, 2, 3, 4, 5]


def test_missing_data_folder_names_the_index(tmp_path):
    with pytest.raises(PerceptionError, match="dataset.json") as err:
        load_dataset(tmp_path, (160, 128))
    assert err.value.reason == "missing_data"


def test_combined_data_sets_keep_each_images_split(tmp_path):
    first = load_dataset(write_synthetic_dataset(tmp_path / "a", 10, size=(160, 120), seed=1), TINY.input_size)
    second = load_dataset(write_synthetic_dataset(tmp_path / "b", 20, size=(160, 120), seed=2), TINY.input_size)
    both = combine_datasets([first, second])
    assert len(both.images) == 30
    for split in ("train", "val", "test"):
        assert both.subset(split) == first.subset(split) + [10 + i for i in second.subset(split)]
    assert both.boxes[10] is second.boxes[0] and both.info == {"sets": [first.info, second.info]}
    smaller = load_dataset(tmp_path / "b", (96, 64))
    with pytest.raises(PerceptionError, match="cannot be combined"):
        combine_datasets([first, smaller])


def test_fine_tuning_keeps_the_pruned_shapes_and_the_history_of_the_weights(tmp_path, monkeypatch):
    from executive.cli import main
    from perception.detector import load_network, save_weights
    from perception.training.detector_training import metadata_for
    from perception.training.pruning import prune_step

    folders = [write_synthetic_dataset(tmp_path / name, 12, size=(160, 120), seed=k) for k, name in enumerate("ab")]
    data = load_dataset(folders[0], TINY.input_size)
    pruned = prune_step(DetectorNet(TINY), TINY.input_size, 0.0, 0.5)
    init = tmp_path / "pruned.pt"
    save_weights(pruned, init, metadata_for(pruned, data, TINY, {"commands": ["train", "prune"], "pruning": {"ratio": 0.5}}))
    out = tmp_path / "tuned.pt"
    argv = ["train-detector", "--data", *map(str, folders), "--init", str(init), "--out", str(out), "--epochs", "1", "--batch-size", "4"]
    monkeypatch.setattr("sys.argv", ["executive", *argv])  # the command line recorded in the metadata
    assert main(argv) == 0
    tuned, metadata = load_network(out)
    assert {k: v.shape for k, v in tuned.state_dict().items()} == {k: v.shape for k, v in pruned.state_dict().items()}
    assert not all(torch.equal(a, b) for a, b in zip(tuned.state_dict().values(), pruned.state_dict().values()))
    assert metadata["pruning"] == {"ratio": 0.5} and metadata["fine_tuning"]["init"] == str(init)
    assert metadata["commands"][:2] == ["train", "prune"] and "--init" in metadata["commands"][-1]
    assert len(metadata["data"]["sets"]) == 2 and metadata["metrics"]["test"]["images"] == 6


def tensors_in(obj):
    if isinstance(obj, torch.Tensor):
        yield obj
    elif isinstance(obj, dict):
        for value in obj.values():
            yield from tensors_in(value)
    elif isinstance(obj, (list, tuple)):
        for value in obj:
            yield from tensors_in(value)


def test_training_on_the_cpu_by_name_gives_the_weights_of_the_default(tmp_path):
    data = load_dataset(write_synthetic_dataset(tmp_path / "data", 12, size=(160, 120)), TINY.input_size)
    runs = []
    for config in (TrainConfig(epochs=1, batch_size=4, threads=1), TrainConfig(epochs=1, batch_size=4, threads=1, device="cpu")):
        torch.manual_seed(0)
        ema, history = train(DetectorNet(TINY), data, config, checkpoint=tmp_path / f"{len(runs)}.ckpt", log=lambda s: None)
        runs.append((ema.state_dict(), history[0]["loss"]))
    (default, default_loss), (named, named_loss) = runs
    assert named_loss == default_loss and all(torch.equal(default[k], named[k]) for k in default)
    assert all(t.device.type == "cpu" for t in tensors_in(torch.load(tmp_path / "1.ckpt", weights_only=False)))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_a_cuda_training_writes_cpu_weights_and_a_checkpoint_that_resumes_on_the_cpu(tmp_path, monkeypatch):
    from executive.cli import main
    from perception.detector import load_network

    folder = write_synthetic_dataset(tmp_path / "data", 12, size=(160, 120))
    out = tmp_path / "detector.pt"
    argv = ["train-detector", "--data", str(folder), "--out", str(out), "--epochs", "1", "--batch-size", "4",
            "--input-size", "160x128", "--device", "cuda"]
    monkeypatch.setattr("sys.argv", ["executive", *argv])
    assert main(argv) == 0
    # Loaded without map_location, every tensor comes back where it was written.
    assert all(t.device.type == "cpu" for t in torch.load(out, weights_only=True)["state_dict"].values())
    checkpoint = out.with_suffix(".ckpt")
    assert all(t.device.type == "cpu" for t in tensors_in(torch.load(checkpoint, weights_only=False)))
    _, metadata = load_network(out)  # the executive's loader
    assert metadata["training"]["device"] == "cuda" and metadata["metrics"]["test"]["images"] > 0
    data = load_dataset(folder, (160, 128))
    resumed, history = train(DetectorNet(DetectorConfig(input_size=(160, 128))), data, TrainConfig(epochs=2, batch_size=4),
                             checkpoint=checkpoint, resume=True, log=lambda s: None)
    assert [h["epoch"] for h in history] == [1, 2] and next(resumed.parameters()).device.type == "cpu"

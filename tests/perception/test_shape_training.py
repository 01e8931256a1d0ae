"""The shape classifier's data, training and weights files."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import torch
from test_shape_crop import bar_frame

from perception.errors import PerceptionError
from perception.shape import CLASSES, HEIGHT_SCALE, MAX_HEIGHT_M, OTHER, ShapeClassifier, ShapeNet, shape_crop
from perception.training.shape_training import ShapeTrainConfig, label_masks, scene_of, train, train_and_save


class Obj:
    def __init__(self, id, category):
        self.id, self.category = id, category


def test_a_mask_is_the_category_it_covers_else_other():
    segmentation = np.full((40, 60), -1)
    segmentation[5:20, 5:25] = 0  # a banana
    segmentation[5:20, 25:45] = 1  # a box beside it
    segmentation[25:35, 5:15] = 2  # a random shape
    objects = [Obj(0, "banana"), Obj(1, "box"), Obj(2, "shape")]
    banana, box, shape = (segmentation == k for k in range(3))
    piece = np.zeros_like(banana)
    piece[5:10, 5:25] = True  # a third of the banana
    labels = label_masks([banana, box, banana | box, shape, piece], segmentation, objects)
    assert [CLASSES[k] for k in labels] == ["banana", "box", OTHER, OTHER, OTHER]


def test_scenes_cycle_through_worlds_scene_types_and_categories():
    drawn = [scene_of(i, 9) for i in range(60)]
    assert {w for w, *_ in drawn} == {"plain", "randomised"} and sum(w == "plain" for w, *_ in drawn) == 15
    assert {c for _, _, c, _ in drawn} == set(CLASSES) - {OTHER}
    assert len({s for *_, s in drawn}) == 60 and min(s for *_, s in drawn) == 900000


@torch.no_grad()
def test_the_network_reads_heights_up_to_its_cap_and_no_higher():
    torch.manual_seed(0)
    model = ShapeNet().eval()
    crop = torch.zeros(1, 2, 64, 64)
    crop[0, 0, 20:44, 24:40] = 1.0
    cap = MAX_HEIGHT_M * HEIGHT_SCALE

    def reading(top: float) -> torch.Tensor:
        view = crop.clone()
        view[0, 1, 20:44, 24:40] = 0.5
        view[0, 1, 28:36, 28:36] = top  # a bump on the object
        return model(view)

    assert torch.equal(reading(2 * cap), reading(cap))  # the arm's pixels read as the cap
    assert not torch.allclose(reading(0.9 * cap), reading(0.6 * cap))  # below it, every height counts


def bars_and_squares(n: int, rng: np.random.Generator):
    """Crops of long bars ("banana") and of squares ("box") at random yaws and camera focal lengths."""
    crops, labels = [], []
    for k in range(n):
        yaw, focal = rng.uniform(0, 180), rng.uniform(200, 400)
        frame, mask = bar_frame(focal, yaw)
        if k % 2:  # a square of the bar's area
            frame, mask = bar_frame(focal, yaw, top=0.03)
            rows, cols = np.nonzero(mask)
            mask = np.zeros_like(mask)
            side = int(np.sqrt(len(rows)))
            r0, c0 = int(rows.mean()) - side // 2, int(cols.mean()) - side // 2
            mask[r0 : r0 + side, c0 : c0 + side] = True
        crops.append(shape_crop(frame, mask))
        labels.append(CLASSES.index("box" if k % 2 else "banana"))
    return np.stack(crops), np.array(labels)


def test_training_learns_shapes_and_its_weights_load(tmp_path):
    torch.set_num_threads(1)
    crops, labels = bars_and_squares(80, np.random.default_rng(0))
    seeds = np.arange(len(crops))  # every tenth held out for validation
    model, figures = train(crops, labels, seeds, ShapeTrainConfig(epochs=8, batch_size=16, lr=3e-3), log=lambda _: None)
    assert figures["val_accuracy"] >= 0.85 and figures["val_crops"] == 8
    folder = tmp_path / "crops"
    folder.mkdir()
    np.savez_compressed(folder / "crops.0-of-1.npz", crops=crops.astype(np.float16), labels=labels, seeds=seeds,
                        meta=json.dumps({"n_scenes": 80, "seed": 3, "shard": [0, 1]}))
    train_and_save([folder], tmp_path / "shapes.pt", ShapeTrainConfig(epochs=8, batch_size=16, lr=3e-3), command="test",
                   log=lambda _: None)
    classifier = ShapeClassifier.load(tmp_path / "shapes.pt")
    frame, bar = bar_frame(300.0, 40.0)
    p = classifier.probabilities(frame, [bar])
    assert p.shape == (1, len(CLASSES)) and np.isclose(p.sum(), 1.0, atol=1e-5)
    assert CLASSES[int(p.argmax())] == "banana"
    # The classifier runs the network with its BatchNorms folded into the convs: the same outputs.
    unfolded = ShapeNet()
    unfolded.load_state_dict(torch.load(tmp_path / "shapes.pt", weights_only=True)["state_dict"])
    x = torch.from_numpy(np.stack([shape_crop(frame, bar)] * 2))
    with torch.no_grad():
        assert torch.allclose(unfolded.eval()(x), classifier.model(x), atol=1e-4)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in classifier.model.modules())
    commands = json.loads((tmp_path / "shapes.json").read_text())["commands"]
    assert commands == [f"executive train-shapes --generate 80 --seed 3 --shard 0/1 --data {folder}", "test"]


def test_broken_or_missing_weights_are_refused_in_one_line(tmp_path):
    with pytest.raises(PerceptionError) as missing:
        ShapeClassifier.load(tmp_path / "nope.pt")
    assert missing.value.reason == "missing_weights" and "train-shapes" in str(missing.value)
    (tmp_path / "bad.pt").write_bytes(b"not a checkpoint")
    (tmp_path / "bad.json").write_text("{}")
    with pytest.raises(PerceptionError) as bad:
        ShapeClassifier.load(tmp_path / "bad.pt")
    assert bad.value.reason == "bad_weights" and "\n" not in str(bad.value)


def test_train_shapes_without_work_or_data_says_so(tmp_path):
    def executive(*args):
        return subprocess.run([sys.executable, "-m", "executive.cli", "train-shapes", *args], capture_output=True, text=True)

    nothing = executive("--data", str(tmp_path))
    assert nothing.returncode == 2 and "nothing to do" in nothing.stderr and len(nothing.stderr.splitlines()) == 1
    empty = executive("--data", str(tmp_path), "--out", str(tmp_path / "w.pt"))
    assert empty.returncode == 2 and "no crops" in empty.stderr and len(empty.stderr.splitlines()) == 1


def test_rendered_crops_hold_each_scenes_category_and_other_shapes(tmp_path):
    pytest.importorskip("hardware.sim")
    from perception.training.shape_training import load_crops, render_crops

    render_crops(tmp_path, 3, seed=3, log=lambda _: None)  # a single, a cluttered and a stacked scene
    crops, labels, seeds, _ = load_crops([tmp_path])
    assert crops.shape[1:] == (2, 64, 64) and len(crops) == len(labels) == len(seeds)
    for i, scene_seed in enumerate(sorted(set(seeds))):
        category = scene_of(i, 3)[2]
        assert CLASSES.index(category) in labels[seeds == scene_seed], category
    assert set(labels) <= set(range(len(CLASSES))) and CLASSES.index(OTHER) in labels

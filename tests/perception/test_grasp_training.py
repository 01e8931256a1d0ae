"""Grasp data generation (analytic antipodal labels) and the grasp network's training loop.

The fixture set tests/fixtures/grasp_data was rendered by scripts/make_grasp_fixtures.py.
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from perception.lift import heights_above_table
from perception.training.datasets import read_jacquard_grasps
from perception.training.grasp_data import (
    GeneratorParams,
    LabelParams,
    generate_dataset,
    label_object,
    list_images,
    read_labelled_image,
)
from perception.training.grasp_training import (
    TrainConfig,
    draw_targets,
    rotate_flip,
    train,
    training_sample,
)
from perception.postprocess import postprocess_net_output

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "grasp_data"


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


def top_down_camera():
    """The workcell camera of jaco2.toml: 0.75 m above the table, looking straight down."""
    K = np.array([[579.4, 0.0, 319.5], [0.0, 579.4, 239.5], [0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = np.column_stack([[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
    T[:3, 3] = [0.0, -0.45, 0.75]
    return K, T


def box_scene(angle_deg=20.0, size_px=(60, 36), height=0.04, neighbour=None):
    """Heights of a box lying on the table (and optionally a tall neighbour block), and the box mask."""
    heights = np.zeros((480, 640), np.float32)
    mask = np.zeros((480, 640), np.uint8)
    cv2.fillPoly(mask, [cv2.boxPoints(((320, 240), size_px, angle_deg)).astype(np.int32)], 1)
    heights[mask > 0] = height
    if neighbour is not None:
        block = np.zeros_like(mask)
        cv2.fillPoly(block, [cv2.boxPoints(neighbour).astype(np.int32)], 1)
        heights[block > 0] = 0.06
    K, T = top_down_camera()
    depth = (0.75 - heights).astype(np.float32)
    return heights_above_table(depth, K, T), mask.astype(bool), K, T


def angle_to(a, b):
    return abs((a - b + math.pi / 2) % math.pi - math.pi / 2)


def test_box_labels_close_across_its_short_side_within_the_friction_cone():
    heights, mask, K, T = box_scene(angle_deg=20.0, size_px=(80, 36))
    labels = label_object(mask, heights, 0.0, K, T)
    assert len(labels) > 20
    short_axis = math.radians(20.0 + 90.0)
    cone = math.atan(LabelParams().friction)
    # The long side (80 px, about 10 cm) is wider than a label may be: every label closes across the short side.
    assert all(angle_to(g.angle, short_axis) <= cone + 1e-6 for g in labels)
    assert all(g.opening_m <= LabelParams().max_opening for g in labels)
    # Opening = the 36 px side plus a margin on each side, converted at the grip height.
    mean_opening_px = np.mean([g.opening_px for g in labels])
    assert 36 < mean_opening_px < 36 + 2 * LabelParams().margin * 800 + 4
    assert all(mask[int(round(g.v)), int(round(g.u))] for g in labels)


def test_a_taller_neighbour_where_a_finger_goes_down_blocks_those_grasps():
    free, mask, K, T = box_scene(angle_deg=0.0)
    blocked, _, _, _ = box_scene(angle_deg=0.0, neighbour=((320, 240 - 30), (120, 12), 0.0))
    vertical = lambda labels: [g for g in labels if angle_to(g.angle, math.pi / 2) < math.radians(20)]
    assert len(vertical(label_object(mask, free, 0.0, K, T))) > 5
    # A block 6 cm high right beside the box's upper long side: no finger can be lowered there.
    assert vertical(label_object(mask, blocked, 0.0, K, T)) == []


def test_rotate_flip_moves_the_rectangles_with_the_image():
    rects = np.array([[100.0, 80.0, 0.3, 60.0, 20.0], [150.0, 150.0, -1.2, 40.0, 15.0]])
    targets = draw_targets(rects)
    for angle, flip in [(0.5, False), (0.5, True), (math.pi / 2, True), (-2.0, False)]:
        image, moved = rotate_flip(targets, rects, angle, flip)
        redrawn = draw_targets(moved)
        a, b = image[0] > 0.5, redrawn[0] > 0.5
        assert (a & b).sum() / (a | b).sum() > 0.85
        # The angle the post-processing reads from the redrawn maps is the moved rectangles' angle.
        decoded = postprocess_net_output(redrawn)
        for u, v, theta, _, _ in moved:
            assert angle_to(decoded.angle[int(round(v)), int(round(u))], theta) < math.radians(3)


def test_targets_read_back_as_the_label_width_and_angle():
    rects = np.array([[112.0, 112.0, 0.7, 45.0, 15.0]])
    maps = postprocess_net_output(draw_targets(rects))
    assert maps.quality[112, 112] > 0.9
    assert angle_to(maps.angle[112, 112], 0.7) < math.radians(2)
    assert maps.width[112, 112] == pytest.approx(45.0, abs=1.5)


def test_fixture_files_load_with_the_jacquard_reader():
    rgb = list_images(FIXTURES, "train")[0]
    image = read_labelled_image(rgb)
    rects = read_jacquard_grasps(str(rgb).replace("_RGB.png", "_grasps.txt"))
    labels = image.all_grasps()
    assert len(rects) == len(labels) > 0
    for r, g in zip(rects[:20], labels[:20]):
        assert r.center == pytest.approx((g.u, g.v), abs=0.01)
        assert angle_to(r.angle, g.angle) < 1e-3
        assert r.length == pytest.approx(g.opening_px, abs=0.01)


def test_training_samples_keep_labels_on_the_objects():
    image = read_labelled_image(list_images(FIXTURES, "train")[1])
    rng = np.random.default_rng(0)
    for _ in range(3):
        x, y = training_sample(image, rng, augment=True)
        assert x.shape == y.shape == (4, 224, 224)
        quality = y[0] > 0.5
        assert quality.any()
        # Label pixels lie on objects, where the depth channel is nearer than the table (jaw-wide
        # rectangles overhang thin parts such as tails, hence not all of them).
        table = np.median(x[0])
        assert np.mean(x[0][quality] < table - 0.005) > 0.6


def test_one_short_epoch_lowers_the_loss_and_resumes_exactly(tmp_path):
    config = TrainConfig(epochs=3, batch_size=1, learning_rate=3e-3, channel_size=4, augment=False, num_threads=1,
                         max_val_images=1)
    out = tmp_path / "w.pt"
    result = train(FIXTURES, out, config, run_dir=tmp_path / "run", log=lambda line: None, progress=False)
    losses = [h["train_loss"] for h in result["history"]]
    assert losses[-1] < losses[0]
    assert out.is_file() and (tmp_path / "run" / "train.log").read_text().count("\n") == 3

    # Interrupted after two epochs, then resumed: the same weights as the uninterrupted run.
    partial_dir = tmp_path / "partial"
    first = train(FIXTURES, tmp_path / "p.pt", config, run_dir=partial_dir, log=lambda line: None, progress=False,
                  stop_after=2)
    assert len(first["history"]) == 2
    resumed = train(FIXTURES, tmp_path / "p.pt", config, resume=True, run_dir=partial_dir, log=lambda line: None,
                    progress=False)
    assert [h["train_loss"] for h in resumed["history"]] == pytest.approx(losses, rel=1e-5)
    a = torch.load(tmp_path / "run" / "checkpoint.pt", weights_only=False)["model"]
    b = torch.load(partial_dir / "checkpoint.pt", weights_only=False)["model"]
    assert all(torch.allclose(a[k].float(), b[k].float(), atol=1e-6) for k in a)


def test_generator_is_deterministic(tmp_path):
    params = GeneratorParams(n_train=1, n_val=0, n_test=1, seed=3, depth_noise=True)
    first = generate_dataset(tmp_path / "a", params)
    second = generate_dataset(tmp_path / "b", params)
    assert first["counts"] == second["counts"]
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*_grasps.txt"))
    assert len(files) == 2
    for name in files:
        text = (tmp_path / "a" / name).read_text()
        assert text and text == (tmp_path / "b" / name).read_text()
    depth_a = cv2.imread(str(next((tmp_path / "a").rglob("*_perfect_depth.tiff"))), cv2.IMREAD_UNCHANGED)
    depth_b = cv2.imread(str(next((tmp_path / "b").rglob("*_perfect_depth.tiff"))), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(depth_a, depth_b)
    # Held-out objects only ever appear in the test split.
    for rgb in list_images(tmp_path / "a", "train"):
        assert not any(o.held_out for o in read_labelled_image(rgb).objects)
    assert any(o.held_out for o in read_labelled_image(list_images(tmp_path / "a", "test")[0]).objects)


def test_trial_check_executes_sampled_labels_in_the_simulation_and_records_them(tmp_path):
    import json
    import shutil

    from perception.training.grasp_data import manifest_path, trial_check_labels

    data = tmp_path / "data"
    shutil.copytree(FIXTURES, data)
    summary = trial_check_labels(data, 4, seed=0, log=lambda line: None)
    assert summary["sampled"] == 4 and summary["executed"] + summary["not_reachable"] == 4
    assert {t["outcome"] for t in summary["trials"]} <= {"held", "dropped", "not_reachable"}
    assert summary["held"] >= 1  # the labels are grasps the simulated gripper can actually hold
    assert json.loads(manifest_path(data).read_text())["trials"]["held"] == summary["held"]


def test_a_checkpoint_resumes_on_another_device(tmp_path):
    config = TrainConfig(epochs=2, batch_size=2, channel_size=4, augment=False, num_threads=1, max_val_images=1)
    run = tmp_path / "run"
    train(FIXTURES, tmp_path / "w.pt", config, run_dir=run, log=lambda line: None, progress=False, stop_after=1)
    checkpoint = torch.load(run / "checkpoint.pt", weights_only=False)
    assert checkpoint["config"]["device"] == "cpu"
    checkpoint["config"]["device"] = "cuda:0"  # as a GPU run writes it (its tensors are CPU tensors either way)
    torch.save(checkpoint, run / "checkpoint.pt")
    resumed = train(FIXTURES, tmp_path / "w.pt", replace(config, device="cpu"), resume=True, run_dir=run,
                    log=lambda line: None, progress=False)
    assert [h["epoch"] for h in resumed["history"]] == [1, 2]


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_a_cuda_epoch_writes_cpu_weights_and_checkpoint(tmp_path):
    config = TrainConfig(epochs=2, batch_size=2, channel_size=4, augment=False, num_threads=1, max_val_images=1,
                         device="cuda")
    out, run = tmp_path / "w.pt", tmp_path / "run"
    train(FIXTURES, out, config, run_dir=run, log=lambda line: None, progress=False, stop_after=1)
    assert all(t.device.type == "cpu" for t in torch.load(out, weights_only=True).values())
    checkpoint = torch.load(run / "checkpoint.pt", weights_only=False)
    assert all(t.device.type == "cpu" for t in checkpoint["model"].values())
    assert all(t.device.type == "cpu" for state in checkpoint["optimizer"]["state"].values() for t in state.values())
    resumed = train(FIXTURES, out, replace(config, device="cpu"), resume=True, run_dir=run, log=lambda line: None,
                    progress=False)
    assert [h["epoch"] for h in resumed["history"]] == [1, 2]

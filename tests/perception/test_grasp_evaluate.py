"""`executive evaluate-grasps` on tiny fixture datasets written by the test."""
from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest
import torch

from executive.cli import main
from executive.commands.evaluate_grasps import evaluate
from perception.training.datasets import open_dataset
from perception.grasp_net import GenerativeResnet, save_state_dict
from perception.types import GraspMaps

torch.set_num_threads(1)


def box_scene(size: int = 256, rect=(100, 120, 60, 30)):
    """RGB and depth of one box on a plane, its mask, and a grasp across its short side (u, v, theta deg, w, h)."""
    u0, v0, bw, bh = rect
    rgb = np.full((size, size, 3), 170, np.uint8)
    depth = np.full((size, size), 0.70, np.float32)
    mask = np.zeros((size, size), bool)
    mask[v0:v0 + bh, u0:u0 + bw] = True
    rgb[mask] = (200, 40, 40)
    depth[mask] = 0.65
    grasp = (u0 + bw / 2 - 0.5, v0 + bh / 2 - 0.5, 90.0, bh + 10.0, 12.0)
    return rgb, depth, mask, grasp


def write_jacquard(root, n_images: int = 10):
    for k in range(n_images):
        rgb, depth, mask, (x, y, theta, w, h) = box_scene()
        folder = root / f"obj{k}"
        folder.mkdir(parents=True)
        prefix = folder / f"0_obj{k}_"
        cv2.imwrite(f"{prefix}RGB.png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        cv2.imwrite(f"{prefix}perfect_depth.tiff", depth)
        cv2.imwrite(f"{prefix}mask.png", mask.astype(np.uint8) * 255)
        (folder / f"0_obj{k}_grasps.txt").write_text(f"{x};{y};{theta};{w};{h}\n")


class PeakAt:
    """Test double of GraspNetwork: one quality peak at a fixed camera pixel with a given angle and width."""

    channel_size = 16
    source = "peak-double"

    def __init__(self, u: int, v: int, angle: float, width: float):
        self.u, self.v, self.angle, self.width = u, v, angle, width

    def crop_size(self, depth, K, T_base_camera=None):
        return 224  # weights that name no training scale

    def predict_arrays(self, rgb, depth, crop):
        h, w = depth.shape
        vs, us = np.mgrid[0:h, 0:w]
        quality = np.exp(-((us - self.u) ** 2 + (vs - self.v) ** 2) / 50.0).astype(np.float32)
        return GraspMaps(quality, np.full((h, w), self.angle, np.float32), np.full((h, w), self.width, np.float32))


def test_evaluation_scores_raw_and_corrected_grasps_with_the_rectangle_metric(tmp_path):
    write_jacquard(tmp_path)
    ds = open_dataset(f"jacquard:{tmp_path}")
    # Raw grasp: on the box, angle 20 degrees off and far too narrow; Algorithm 1 fixes both.
    double = PeakAt(122, 128, math.radians(70), 12.0)
    figures = evaluate(ds, list(range(len(ds))), double, margin_px=5.0)
    assert figures["images"] == 10 and figures["corrections_applied"] == 10
    assert figures["accuracy_raw"] == 0.0 and figures["accuracy_corrected"] == 1.0
    assert figures["accuracy_network_peak"] == 0.0
    off_target = evaluate(ds, [0], PeakAt(10, 10, 0.0, 40.0), margin_px=5.0)
    assert off_target["no_grasp_in_mask"] == 1 and off_target["accuracy_corrected"] == 0.0


def test_command_prints_the_table_and_json(tmp_path, capsys):
    write_jacquard(tmp_path / "jacquard")
    torch.manual_seed(0)
    weights = tmp_path / "net.pt"
    save_state_dict(GenerativeResnet(channel_size=4), weights)
    assert main(["evaluate-grasps", "--dataset", f"jacquard:{tmp_path / 'jacquard'}", "--weights", str(weights),
                 "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["images_evaluated"] == 1 and report["split"] == "image" and report["margin_px"] == 5.0
    assert 0.0 <= report["accuracy_raw"] <= 1.0 and report["mask_source"] == "dataset mask files"
    assert main(["evaluate-grasps", "--dataset", f"jacquard:{tmp_path / 'jacquard'}", "--weights", str(weights),
                 "--split", "object"]) == 0
    table = capsys.readouterr().out
    assert "accuracy raw" in table and "accuracy corrected" in table and "images evaluated" in table
    assert main(["evaluate-grasps", "--dataset", f"jacquard:{tmp_path / 'jacquard'}", "--weights", str(weights),
                 "--split", "all", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["images_evaluated"] == 10  # every image, not a test split


def test_command_errors_are_one_line(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["evaluate-grasps", "--dataset", f"cornell:{tmp_path / 'empty'}"]) == 2
    err = capsys.readouterr().err.strip()
    assert "no Cornell files" in err and "\n" not in err


def test_cornell_masks_come_from_the_segmenter_with_a_box_prompt(tmp_path):
    pytest.importorskip("perception.segmentation")
    rgb, depth, mask, _ = box_scene(size=480, rect=(300, 220, 60, 30))
    rgb = np.pad(rgb, ((0, 0), (80, 80), (0, 0)), mode="edge")
    depth = np.pad(depth, ((0, 0), (80, 80)), mode="edge")
    cv2.imwrite(str(tmp_path / "pcd0100r.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(tmp_path / "pcd0100d.tiff"), depth)
    u0, v0 = 380, 220  # box corner after padding
    (tmp_path / "pcd0100cpos.txt").write_text(f"{u0 + 30 - 0.5} {v0 - 5}\n{u0 + 30 - 0.5} {v0 + 35}\n"
                                              f"{u0 + 18} {v0 + 35}\n{u0 + 18} {v0 - 5}\n")
    ds = open_dataset(f"cornell:{tmp_path}")
    figures = evaluate(ds, [0], PeakAt(u0 + 25, v0 + 12, math.radians(70), 12.0), margin_px=10.0)
    assert figures["mask_failures"] == 0 and figures["corrections_applied"] == 1
    assert figures["accuracy_corrected"] == 1.0


def test_in_the_cornell_layout_a_bowl_keeps_its_wall_grasp_and_an_open_box_is_grasped_across(tmp_path):
    from executive.commands.evaluate_grasps import _cornell_frame, _union_box
    from perception.correction import CorrectionParams, correct_grasp
    from perception.metric import is_grasp_correct
    from perception.segmentation import BoxPrompt, segment
    from perception.types import Grasp2D
    from tests.benchmarks import load_script

    script = load_script("render_cornell_layout")
    assert script.render_set(tmp_path, images=5, seed=0, rectangles=0, log=lambda line: None) == 5
    dataset = open_dataset(f"cornell:{tmp_path}")
    for index, kind in ((3, "bowl"), (4, "open_box")):
        assert script.KINDS[index] == kind
        sample = dataset[index]
        target = segment(_cornell_frame(sample), BoxPrompt(*_union_box(sample.rectangles)))
        assert target.inside is not None, kind
        rows, cols = np.nonzero(target.mask)
        row = int(np.median(rows))
        left = int(cols[rows == row].min())
        on_wall = Grasp2D((left + 4.0, float(row)), 0.0, 30.0, 0.9)  # across the left wall
        result = correct_grasp(on_wall, target, CorrectionParams(margin_px=25.0, max_width_px=224.0))
        if kind == "bowl":
            assert result.reason == "centroid_in_container" and result.grasp == on_wall
        else:
            assert result.reason == "across_box" and is_grasp_correct(result.grasp, sample.rectangles)

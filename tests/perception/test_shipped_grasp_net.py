"""The shipped grasp network weights (perception/weights/grasp_net.pt) and their metadata.

The scene is a fixed rendered fixture (tests/fixtures/grasp_data, made by
scripts/make_grasp_fixtures.py) holding objects of the held-out categories,
which the network never saw in training.
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from perception.correction import correct_grasp
from perception.training.grasp_data import read_labelled_image
from perception.grasp_net import DEFAULT_WEIGHTS, GraspNetwork
from perception.training.grasp_training import executive_correction, frame_of, image_rects
from perception.metric import grasp_matches
from perception.postprocess import PostprocessParams
from perception.preprocess import CropTransform
from perception.selection import select_grasps

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "grasp_data"
METADATA = DEFAULT_WEIGHTS.with_suffix(".json")
SCENE = FIXTURES / "test" / "000002_stacked_RGB.png"


@pytest.fixture(scope="module")
def network():
    torch.set_num_threads(1)
    return GraspNetwork.load()


def test_shipped_weights_load_and_match_their_metadata(network):
    meta = json.loads(METADATA.read_text())
    assert DEFAULT_WEIGHTS.stat().st_size <= 5 * 1024 * 1024
    assert meta["sha256"] == hashlib.sha256(DEFAULT_WEIGHTS.read_bytes()).hexdigest()
    assert meta["channel_size"] == network.channel_size
    assert meta["outputs"]["width_scale_px"] == PostprocessParams().width_scale_px
    assert meta["input"]["size"] == 224
    table = meta["accuracy"]
    assert table["ours"]["test_held_out_objects"]["objects"] > 0
    assert table["reference"]["test_held_out_objects"]["objects"] == table["ours"]["test_held_out_objects"]["objects"]


def test_best_in_mask_grasp_lands_on_held_out_objects_of_a_fixed_scene(network):
    image = read_labelled_image(SCENE)
    frame = frame_of(image)
    held_out = [o for o in image.objects if o.held_out and o.grasps]
    assert held_out
    for obj in held_out:
        mask = image.object_mask(obj.index)
        vs, us = np.nonzero(mask)
        crop = CropTransform.around((float(us.mean()), float(vs.mean())), mask.shape)
        maps = network.predict(frame, crop)
        best = select_grasps(maps, mask, k=1)[0]
        u, v = (int(round(c)) for c in best.center)
        assert mask[v, u], f"{obj.name}: best grasp at {best.center} is off the object"
        truth = image_rects(image, [obj])
        corrected = correct_grasp(best, mask, executive_correction(frame, best, mask)).grasp
        assert grasp_matches(corrected, truth), f"{obj.name}: corrected grasp {corrected} matches no label"

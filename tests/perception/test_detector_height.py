"""The detector's height channel: heights from a frame's depth, data sets that carry them, an RGB network that gains them."""
import dataclasses
import json

import cv2
import numpy as np
import pytest
import torch

from perception.bench import synthetic_box_scene
from perception.detector import (
    HEIGHT_CHANNEL, RGB_CHANNELS, Detector, DetectorConfig, DetectorNet, height_image, model_input, save_weights,
)
from perception.errors import PerceptionError
from perception.training.detector_training import add_height_channel, augment, load_dataset, metadata_for
from synthetic_detection import write_synthetic_dataset

torch.set_num_threads(1)
TINY = DetectorConfig(widths=(8, 8, 16, 16, 16), head_width=8, input_size=(160, 128))
WITH_HEIGHT = RGB_CHANNELS + (HEIGHT_CHANNEL,)


def test_the_height_channel_is_millimetres_above_the_table_and_zero_in_depth_holes():
    frame, box = synthetic_box_scene(0, size=(0.06, 0.035, 0.05), depth_noise=False)
    depth = frame.depth.copy()
    depth[:40] = 0.0  # a band the sensor missed
    heights = height_image(depth, frame.K, frame.T_base_camera, (320, 240))
    assert heights.shape == (240, 320) and heights.dtype == np.uint8
    on_box = cv2.resize(box.astype(np.uint8), (320, 240), interpolation=cv2.INTER_NEAREST).astype(bool)
    on_box = cv2.erode(on_box.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert np.median(heights[on_box]) == pytest.approx(50, abs=1)
    table = ~cv2.dilate(on_box.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
    table[:20] = False
    assert np.percentile(heights[table], 99) <= 1
    assert not heights[:20].any()


def test_a_height_model_reads_the_frames_depth_and_an_rgb_model_does_not():
    frame, _ = synthetic_box_scene(0, depth_noise=False)
    flat = dataclasses.replace(frame, depth=np.full_like(frame.depth, frame.T_base_camera[2, 3]))
    rgb_input, scale = model_input(frame, (256, 192))
    assert rgb_input.shape == (192, 256, 3) and scale == pytest.approx(0.4)
    boxed, _ = model_input(frame, (256, 192), WITH_HEIGHT)
    assert boxed.shape == (192, 256, 4)
    np.testing.assert_array_equal(boxed[:, :, :3], rgb_input)
    assert boxed[:, :, 3].max() >= 45 and not model_input(flat, (256, 192), WITH_HEIGHT)[0][:, :, 3].any()
    with pytest.raises(PerceptionError) as info:
        model_input(dataclasses.replace(frame, depth=frame.depth[:100]), (256, 192), WITH_HEIGHT)
    assert info.value.reason == "bad_frame"


def test_an_rgb_network_that_gains_the_height_channel_starts_as_it_was():
    torch.manual_seed(0)
    model = DetectorNet(TINY).eval()
    x = torch.rand(2, 3, 128, 160)
    before = [t.clone() for level in model(x) for t in level]
    add_height_channel(model)
    assert model.stem.conv.in_channels == 4
    after = [t for level in model(torch.cat((x, torch.rand(2, 1, 128, 160)), 1)) for t in level]
    for a, b in zip(before, after):
        torch.testing.assert_close(a, b)
    with pytest.raises(PerceptionError):
        add_height_channel(model)


def with_heights(folder, value: int):
    """The synthetic set with a constant height image per picture."""
    index = json.loads((folder / "dataset.json").read_text())
    (folder / "heights").mkdir()
    for k, entry in enumerate(index["images"]):
        h, w = cv2.imread(str(folder / entry["file"])).shape[:2]
        entry["height_file"] = f"heights/{k:05d}.png"
        cv2.imwrite(str(folder / entry["height_file"]), np.full((h, w), value, np.uint8))
    (folder / "dataset.json").write_text(json.dumps(index))
    return folder


def test_a_data_set_with_heights_loads_four_channels_whose_heights_augmentation_keeps(tmp_path):
    folder = write_synthetic_dataset(tmp_path / "set", 4, size=(160, 120), seed=0)
    with pytest.raises(PerceptionError) as info:
        load_dataset(folder, TINY.input_size, WITH_HEIGHT)
    assert info.value.reason == "bad_data" and "--height" in str(info.value)
    data = load_dataset(with_heights(folder, 77), TINY.input_size, WITH_HEIGHT)
    image = data.images[0]
    assert image.shape == (128, 160, 4)
    assert set(np.unique(image[:, :, 3])) == {0, 77}  # the image, and the letterbox's table-level padding
    rng = np.random.default_rng(3)
    for _ in range(5):
        moved, _, _ = augment(image, data.boxes[0], data.labels[0], rng)
        assert moved.shape == image.shape
        assert set(np.unique(moved[:, :, 3])) <= {0, 77} | set(range(1, 77))  # moved and blended at edges, never recoloured
        assert (moved[:, :, 3] == 77).mean() > 0.5


def test_saved_height_weights_load_as_a_detector_that_reads_heights(tmp_path):
    folder = with_heights(write_synthetic_dataset(tmp_path / "set", 4, size=(160, 120), seed=0), 10)
    data = load_dataset(folder, TINY.input_size, WITH_HEIGHT)
    config = dataclasses.replace(TINY, channels=WITH_HEIGHT)
    model = DetectorNet(config)
    save_weights(model, tmp_path / "h.pt", metadata_for(model, data, config, {}))
    detector = Detector.load(tmp_path / "h.pt")
    assert detector.channels == WITH_HEIGHT and detector.model.stem.conv.in_channels == 4
    frame, _ = synthetic_box_scene(0)
    assert isinstance(detector.detect(frame), list)
    meta = json.loads((tmp_path / "h.json").read_text())
    meta["input_channels"] = ["R", "G", "B", "infrared"]
    (tmp_path / "h.json").write_text(json.dumps(meta))
    with pytest.raises(PerceptionError) as info:
        Detector.load(tmp_path / "h.pt")
    assert info.value.reason == "bad_weights"

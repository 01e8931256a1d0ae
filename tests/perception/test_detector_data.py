"""Rendering the detector's data set from the simulation."""
import json

import numpy as np

from perception.detector import CATEGORIES
from perception.training.detector_data import RenderConfig, render_dataset


def test_per_category_images_hold_their_category_on_a_support(tmp_path):
    config = RenderConfig(n_images=2, seed=7, scenes=("stacked",), per_category=True)
    index = render_dataset(tmp_path, config, log=lambda s: None, command="executive train-detector --generate 2")
    assert [e["scene"] for e in index["images"]] == ["stacked", "stacked"]
    for i, entry in enumerate(index["images"]):
        assert i in entry["labels"], f"image {i} lacks a {CATEGORIES[i]}: {entry}"
        assert (tmp_path / entry["file"]).is_file()
    saved = json.loads((tmp_path / "dataset.json").read_text())
    assert saved["generator"]["per_category"] is True and saved["command"].startswith("executive train-detector")
    assert sorted(sum(saved["splits"].values(), [])) == [0, 1]


def test_a_randomised_world_set_shows_other_colours_from_another_camera(tmp_path):
    import cv2

    plain = render_dataset(tmp_path / "plain", RenderConfig(n_images=2, seed=7, scenes=("single",)), log=lambda s: None)
    randomised = render_dataset(tmp_path / "rw", RenderConfig(n_images=2, seed=7, scenes=("single",), world="randomised"),
                                log=lambda s: None)
    assert [e["seed"] for e in plain["images"]] == [e["seed"] for e in randomised["images"]]  # the same scenes
    assert randomised["generator"]["world"] == "randomised"
    for a, b in zip(plain["images"], randomised["images"]):
        assert a["labels"] == b["labels"]  # the same objects are labelled ...
        assert a["boxes"] != b["boxes"]  # ... where another camera sees them
        image_a = cv2.imread(str(tmp_path / "plain" / a["file"]))
        image_b = cv2.imread(str(tmp_path / "rw" / b["file"]))
        assert np.abs(image_a.astype(int) - image_b.astype(int)).mean() > 10


def test_a_folder_whose_images_are_all_rendered_is_indexed_again_without_rendering(tmp_path):
    config = RenderConfig(n_images=2, seed=7, scenes=("single",))
    first = render_dataset(tmp_path, config, log=lambda s: None)
    (tmp_path / "dataset.json").unlink()
    again = render_dataset(tmp_path, config, log=lambda s: None)
    assert again["images"] == first["images"] and again["generator"]["camera_size"] == [640, 480]


def test_a_set_with_heights_stores_the_noisy_sensors_height_of_each_labelled_object(tmp_path):
    import cv2

    index = render_dataset(tmp_path, RenderConfig(n_images=2, seed=7, scenes=("single",), heights=True), log=lambda s: None)
    for entry in index["images"]:
        heights = cv2.imread(str(tmp_path / entry["height_file"]), cv2.IMREAD_GRAYSCALE)
        assert heights.shape == (240, 320)
        u0, v0, u1, v1 = (int(round(x)) for x in entry["boxes"][0])
        assert np.percentile(heights[v0:v1, u0:u1], 90) >= 15  # every category stands 1.5 cm or more off the table
        assert np.median(heights) <= 2  # the table

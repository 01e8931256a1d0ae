"""Rendering the detector's data set from the simulation."""
import json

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

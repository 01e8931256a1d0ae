"""Grasp data for generalization: the randomised world and household families, pixel-scale augmentation,
and fine-tuning from given weights."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from hardware.sim.objects import FAMILIES
from perception.grasp_net import save_state_dict
from perception.preprocess import table_pixels_per_metre
from perception.training.grasp_data import (HELD_OUT_FAMILIES, GeneratorParams, generate_dataset, list_images,
                                            read_labelled_image)
from perception.training.grasp_training import TrainConfig, sample_scale, train, training_images, training_sample

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "grasp_data"


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


def test_randomised_household_data_holds_its_target_families_in_their_own_worlds(tmp_path):
    params = GeneratorParams(n_train=3, n_val=0, n_test=1, seed=4, scene_kinds=("single",), world="randomised",
                             targets=FAMILIES,
                             held_out_categories=GeneratorParams.held_out_categories + HELD_OUT_FAMILIES)
    generate_dataset(tmp_path, params, log=lambda line: None)
    images = [read_labelled_image(p) for split in ("train", "test") for p in list_images(tmp_path, split)]
    assert len(images) == 4
    for image in images:
        assert image.scene["world"] == "randomised"
        assert image.scene["target"] in FAMILIES
        assert image.scene["target"] in {o.category for o in image.objects}  # the scene holds its target
    for rgb in list_images(tmp_path, "train"):
        assert not any(o.held_out or o.category in HELD_OUT_FAMILIES for o in read_labelled_image(rgb).objects)
    # Each image is seen by its own randomised camera, not the workcell's.
    scales = {round(table_pixels_per_metre(i.depth, i.K, i.T_base_camera)) for i in images}
    assert len(scales) == len(images)
    assert any(o.grasps for i in images for o in i.objects)


def _width_px(targets: np.ndarray) -> float:
    """The median opening (net pixels) drawn in a target's width map where its quality is 1."""
    return float(np.median(targets[3][targets[0] > 0.5]) * 112.0)


def test_samples_are_shown_at_the_training_scale_times_the_jitter():
    image = read_labelled_image(list_images(FIXTURES, "train")[1])
    own = table_pixels_per_metre(image.depth, image.K, image.T_base_camera)
    plain_x, plain_y = training_sample(image, np.random.default_rng(5), augment=False)
    same_x, same_y = training_sample(image, np.random.default_rng(5), augment=False, pixels_per_metre=own)
    assert np.array_equal(plain_x, same_x) and np.array_equal(plain_y, same_y)  # at its own scale: untouched

    _, zoomed = training_sample(image, np.random.default_rng(5), augment=False, pixels_per_metre=1.5 * own)
    assert _width_px(zoomed) == pytest.approx(1.5 * _width_px(plain_y), rel=0.1)

    widths = [_width_px(training_sample(image, np.random.default_rng(s), augment=False, pixels_per_metre=own,
                                        scale_jitter=0.3)[1]) for s in range(12)]
    assert widths == [_width_px(training_sample(image, np.random.default_rng(s), augment=False,
                                                pixels_per_metre=own)[1]) for s in range(12)]  # no augment, no jitter
    jittered = [_width_px(training_sample(image, np.random.default_rng(s), augment=True, pixels_per_metre=own,
                                          scale_jitter=0.3)[1]) for s in range(12)]
    assert max(jittered) / min(jittered) > 1.2


def test_fine_tuning_starts_from_the_given_weights(tmp_path):
    from perception.grasp_net import GenerativeResnet

    torch.manual_seed(1)
    start = GenerativeResnet(4, 4)
    save_state_dict(start, tmp_path / "start.pt")
    config = TrainConfig(epochs=1, batch_size=2, learning_rate=1e-9, channel_size=4, augment=False, num_threads=1,
                         max_val_images=1, init=str(tmp_path / "start.pt"))
    train(FIXTURES, tmp_path / "tuned.pt", config, run_dir=tmp_path / "run", log=lambda line: None, progress=False)
    tuned = torch.load(tmp_path / "tuned.pt", weights_only=True)
    assert torch.allclose(tuned["conv1.weight"], start.state_dict()["conv1.weight"], atol=1e-6)
    fresh_config = TrainConfig(epochs=1, batch_size=2, learning_rate=1e-9, channel_size=4, augment=False,
                               num_threads=1, max_val_images=1)
    train(FIXTURES, tmp_path / "fresh.pt", fresh_config, run_dir=tmp_path / "fresh", log=lambda line: None,
          progress=False)
    fresh = torch.load(tmp_path / "fresh.pt", weights_only=True)
    assert not torch.allclose(fresh["conv1.weight"], start.state_dict()["conv1.weight"], atol=1e-3)

    wrong = TrainConfig(epochs=1, channel_size=8, init=str(tmp_path / "start.pt"))
    from perception.errors import PerceptionError
    with pytest.raises(PerceptionError, match="--channel-size 4"):
        train(FIXTURES, tmp_path / "x.pt", wrong, run_dir=tmp_path / "x", log=lambda line: None, progress=False)


def test_extra_data_folders_join_the_training_and_the_scale(tmp_path):
    import shutil

    shutil.copytree(FIXTURES, tmp_path / "a")
    randomised = tmp_path / "rw"
    generate_dataset(randomised, GeneratorParams(n_train=2, n_val=1, n_test=1, seed=6, scene_kinds=("single",),
                                                 world="randomised"), log=lambda line: None)
    alone, both = TrainConfig(), TrainConfig(extra_data=(str(randomised),))
    assert training_images(tmp_path / "a", both, "train") == [*list_images(tmp_path / "a", "train"),
                                                             *list_images(randomised, "train")]
    assert len(training_images(tmp_path / "a", both, "val")) == len(list_images(tmp_path / "a", "val")) + 1
    # One camera: its own scale; with the randomised cameras beside it, the median of all of them.
    image = read_labelled_image(list_images(tmp_path / "a", "train")[0])
    assert sample_scale(tmp_path / "a", alone) == table_pixels_per_metre(image.depth, image.K, image.T_base_camera)
    scales = [table_pixels_per_metre(i.depth, i.K, i.T_base_camera)
              for i in map(read_labelled_image, training_images(tmp_path / "a", both, "train"))]
    assert sample_scale(tmp_path / "a", both) == pytest.approx(float(np.median(scales)))
    assert len({round(x) for x in scales}) > 1  # the randomised cameras' scales are among them

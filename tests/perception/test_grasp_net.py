"""GR-ConvNet loading (state dict, pickled module, refusals), folding and inference on the reference checkpoint."""
from __future__ import annotations

import os
import pickle
import sys
import types
from pathlib import Path

import numpy as np
import pytest
import torch

from hardware.types import RGBDFrame
from perception import grasp_net
from perception.errors import PerceptionError
from perception.folding import fold_batchnorm
from perception.grasp_net import GenerativeResnet, GraspNetwork, configure_threads, read_checkpoint

torch.set_num_threads(1)

REFERENCE = Path(__file__).resolve().parents[2].parent / "shared/models/grconvnet3-cornell-rgbd-ch16.pt"
needs_reference = pytest.mark.skipif(not REFERENCE.is_file(), reason=f"reference checkpoint {REFERENCE} is absent "
                                                                     "(it lives in ../shared/models beside the checkout)")


def _random_bn_network(channel_size: int = 8, seed: int = 0) -> GenerativeResnet:
    """An eval-mode network whose BatchNorms have non-trivial statistics, so folding has work to do."""
    torch.manual_seed(seed)
    model = GenerativeResnet(channel_size=channel_size)
    for m in model.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.5, 0.5)
            m.running_var.uniform_(0.5, 2.0)
            m.weight.data.uniform_(0.5, 1.5)
            m.bias.data.uniform_(-0.2, 0.2)
    return model.eval()


def _frame(h: int = 480, w: int = 640, seed: int = 0) -> RGBDFrame:
    rng = np.random.default_rng(seed)
    depth = np.full((h, w), 0.7, np.float32)
    depth[200:260, 300:360] = 0.65
    return RGBDFrame(rng.integers(0, 255, (h, w, 3), dtype=np.uint8), depth, np.eye(3), np.eye(4), 0.0)


@needs_reference
def test_reference_checkpoint_loads_and_gives_finite_maps_over_the_camera_image():
    net = GraspNetwork.load(REFERENCE)
    assert net.channel_size == 16
    maps = net.predict(_frame())
    for m in (maps.quality, maps.angle, maps.width):
        assert m.shape == (480, 640) and m.dtype == np.float32 and np.isfinite(m).all()
    crop = net.default_crop(_frame())
    rows, cols = crop.camera_slices
    outside = np.ones((480, 640), bool)
    outside[rows, cols] = False
    assert (maps.quality[outside] == 0).all() and maps.quality[rows, cols].max() > 0
    assert (np.abs(maps.angle) <= np.pi / 2 + 1e-6).all() and (maps.width >= 0).all()


@needs_reference
def test_reference_state_dict_round_trips_through_the_architecture():
    state = torch.load(REFERENCE, weights_only=True)
    model = grasp_net.network_from_state_dict(state, str(REFERENCE))
    assert sum(p.numel() for p in model.parameters()) == 479_156
    assert set(model.state_dict()) == set(state)


def test_folded_channels_last_network_matches_the_unfolded_one():
    model = _random_bn_network()
    x = torch.randn(1, 4, 224, 224)
    with torch.no_grad():
        reference = torch.cat(model(x), 1)
        folded = torch.cat(fold_batchnorm(model)(x), 1)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in fold_batchnorm(model).modules())
    assert torch.allclose(reference, folded, atol=1e-4, rtol=1e-4)
    fast = GraspNetwork(model, "test", fold=True, channels_last=True).infer(x[0].numpy())
    plain = GraspNetwork(model, "test", fold=False, channels_last=False).infer(x[0].numpy())
    np.testing.assert_allclose(fast, reference[0].numpy(), atol=1e-4, rtol=1e-4)
    np.testing.assert_allclose(plain, reference[0].numpy(), atol=1e-5, rtol=1e-5)


def test_channel_size_is_read_from_the_checkpoint(tmp_path):
    path = tmp_path / "ch8.pt"
    grasp_net.save_state_dict(_random_bn_network(8), path)
    assert GraspNetwork.load(path).channel_size == 8
    wrapped = tmp_path / "wrapped.pt"
    torch.save({"epoch": 3, "state_dict": _random_bn_network(8).state_dict()}, wrapped)
    assert GraspNetwork.load(wrapped).channel_size == 8


def _install_original_module(monkeypatch) -> type:
    """Make `inference.models.grconvnet3.GenerativeResnet` importable, as in the original repository."""
    names = ["inference", "inference.models", "inference.models.grconvnet3"]
    modules = [types.ModuleType(n) for n in names]
    for n, m in zip(names, modules):
        monkeypatch.setitem(sys.modules, n, m)
    original = type("GenerativeResnet", (GenerativeResnet,), {"__module__": names[-1]})
    original.__qualname__ = "GenerativeResnet"
    modules[-1].GenerativeResnet = original
    return original


@pytest.mark.filterwarnings("ignore:Couldn't retrieve source code")
@pytest.mark.parametrize("zip_format", [True, False], ids=["zip", "legacy"])
def test_original_pickled_module_is_read_through_stubs_without_importing_its_classes(tmp_path, monkeypatch,
                                                                                      zip_format):
    original_cls = _install_original_module(monkeypatch)
    source = _random_bn_network(8, seed=3)
    model = original_cls(channel_size=8)
    model.load_state_dict(source.state_dict())
    model.dropout_flag = True  # plain attributes of the original module come along and are ignored
    path = tmp_path / "epoch_30_iou_0.97"
    torch.save(model.eval(), path, _use_new_zipfile_serialization=zip_format)
    for name in ("inference.models.grconvnet3", "inference.models", "inference"):
        monkeypatch.delitem(sys.modules, name)  # the loader must not need (or import) the original code

    tensors = read_checkpoint(path)
    assert set(tensors) == set(source.state_dict())
    x = np.random.default_rng(0).standard_normal((4, 224, 224)).astype(np.float32)
    loaded = GraspNetwork.load(path).infer(x)
    expected = GraspNetwork(source, "source").infer(x)
    np.testing.assert_allclose(loaded, expected, atol=1e-5)
    assert "inference" not in sys.modules


class _RunsCode:
    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def test_a_checkpoint_that_tries_to_execute_code_is_refused(tmp_path):
    marker = tmp_path / "pwned"
    evil = tmp_path / "evil.pt"
    torch.save({"conv1.weight": _RunsCode(marker)}, evil)
    with pytest.raises(PerceptionError) as info:
        GraspNetwork.load(evil)
    assert info.value.reason == "unsafe_checkpoint" and str(evil) in str(info.value) and "system" in str(info.value)
    legacy = tmp_path / "legacy.pkl"
    legacy.write_bytes(pickle.dumps(_RunsCode(marker), protocol=2))
    with pytest.raises(PerceptionError) as info:
        GraspNetwork.load(legacy)
    assert info.value.reason == "unsafe_checkpoint"
    assert not marker.exists()


def test_non_checkpoints_and_other_architectures_are_refused_naming_the_file(tmp_path):
    text = tmp_path / "notes.pt"
    text.write_text("not a checkpoint\n")
    with pytest.raises(PerceptionError) as info:
        GraspNetwork.load(text)
    assert info.value.reason == "bad_weights" and str(text) in str(info.value)

    other = tmp_path / "linear.pt"
    torch.save(torch.nn.Linear(3, 2).state_dict(), other)
    with pytest.raises(PerceptionError) as info:
        GraspNetwork.load(other)
    assert info.value.reason == "bad_weights" and "conv1.weight" in str(info.value)

    state = _random_bn_network(8).state_dict()
    state["res3.conv1.weight"] = torch.zeros(16, 32, 3, 3)
    wrong_shape = tmp_path / "wrong_shape.pt"
    torch.save(state, wrong_shape)
    with pytest.raises(PerceptionError) as info:
        GraspNetwork.load(wrong_shape)
    assert info.value.reason == "bad_weights" and "res3.conv1.weight" in str(info.value)

    del state["res3.conv1.weight"]
    missing_key = tmp_path / "missing_key.pt"
    torch.save(state, missing_key)
    with pytest.raises(PerceptionError, match="missing res3.conv1.weight"):
        GraspNetwork.load(missing_key)


def test_missing_weights_say_how_to_get_them(tmp_path, monkeypatch):
    monkeypatch.setattr(grasp_net, "DEFAULT_WEIGHTS", tmp_path / "grasp_net.pt")
    with pytest.raises(PerceptionError) as info:
        GraspNetwork.load()
    message = str(info.value)
    assert info.value.reason == "missing_weights" and "--weights" in message and "executive train-grasp-net" in message
    assert "\n" not in message
    with pytest.raises(PerceptionError) as info:
        GraspNetwork.load(tmp_path / "nowhere.pt")
    assert info.value.reason == "missing_weights"


def test_thread_count_is_capped_but_never_raised_behind_the_callers_back():
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(1)
        assert configure_threads() == 1
        assert configure_threads(2) == 2
        assert configure_threads() <= min(4, os.cpu_count())
    finally:
        torch.set_num_threads(before)


def test_small_images_are_seen_whole_and_resized():
    net = GraspNetwork(_random_bn_network(4), "test")
    frame = _frame(h=120, w=160)
    crop = net.default_crop(frame)
    assert (crop.size, crop.u0, crop.v0, crop.out_size) == (120, 20, 0, 224)
    maps = net.predict(frame)
    assert maps.quality.shape == (120, 160) and maps.quality[:, :20].max() == 0 and maps.quality[:, 20:140].max() > 0


def _looking_down(height: float) -> np.ndarray:
    """A camera ``height`` m above the table, optical axis straight down (OpenCV frame: x right, y down)."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[2, 3] = height
    return T


def test_the_crop_shows_the_table_at_the_scale_the_weights_were_trained_at():
    K = np.array([[580.0, 0, 320], [0, 580.0, 240], [0, 0, 1]])
    net = GraspNetwork(_random_bn_network(), "test", pixels_per_metre=580.0 / 0.75)
    depth = np.full((480, 640), 0.75, np.float32)
    assert net.crop_size(depth, K, _looking_down(0.75)) == 224  # the training camera: no resize
    assert net.crop_size(depth, K, _looking_down(1.0)) == 168  # farther: a smaller crop, enlarged to 224
    assert net.crop_size(depth, K, _looking_down(0.5)) == 336
    # Without a usable pose (a dataset image) the distance is the central depth's median, objects and holes aside.
    depth_06 = np.full((480, 640), 0.6, np.float32)
    depth_06[230:250, 300:340] = 0.55
    depth_06[100:140, 200:260] = 0.0
    assert net.crop_size(depth_06, K, np.eye(4)) == 280
    assert net.crop_size(depth, K, _looking_down(0.05)) == 480  # never beyond the image's short side
    crop = net.default_crop(RGBDFrame(np.zeros((480, 640, 3), np.uint8), depth, K, _looking_down(1.0), 0.0))
    assert (crop.size, crop.out_size) == (168, 224)
    assert GraspNetwork(_random_bn_network(), "test").crop_size(depth, K, _looking_down(1.0)) == 224  # scale unknown


def test_shipped_weights_name_their_training_scale_and_a_broken_metadata_file_is_one_clear_error(tmp_path):
    assert GraspNetwork.load().pixels_per_metre == pytest.approx(772.55, abs=0.01)  # 0.75 m, 45 degree field of view
    weights = tmp_path / "net.pt"
    grasp_net.save_state_dict(_random_bn_network(), weights)
    assert GraspNetwork.load(weights).pixels_per_metre is None
    weights.with_suffix(".json").write_text("{not json")
    with pytest.raises(PerceptionError, match="net.json: cannot read the weights' metadata"):
        GraspNetwork.load(weights)

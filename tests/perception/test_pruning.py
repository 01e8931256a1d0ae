"""Structured pruning of the detector (Algorithm 2) on a tiny model."""
import pytest
import torch

from perception.detector import DetectorConfig, DetectorNet, flatten_outputs
from perception.training.detector_training import TrainConfig, load_dataset
from perception.training.pruning import PruneConfig, count_macs_and_params, format_table, prune_detector, prune_step
from synthetic_detection import write_synthetic_dataset

torch.set_num_threads(1)
TINY = DetectorConfig(widths=(8, 16, 16, 32, 32), head_width=8, input_size=(96, 64))


def test_one_pruning_step_keeps_the_model_runnable_and_smaller():
    model = DetectorNet(TINY)
    macs0, params0 = count_macs_and_params(model, TINY.input_size)
    head_out = [level.cls[-1].out_channels for level in model.head]
    prune_step(model, TINY.input_size, 0.0, 0.5)
    macs1, params1 = count_macs_and_params(model, TINY.input_size)
    assert params1 < 0.5 * params0 and macs1 < macs0
    assert model.stage4[0].conv.out_channels == 16
    # the head is excluded: its own widths and the class outputs are unchanged
    assert [level.cls[-1].out_channels for level in model.head] == head_out
    assert all(level.box[0].conv.out_channels == 8 for level in model.head)
    boxes, logits, _ = flatten_outputs(model(torch.rand(2, 3, 64, 96)))
    assert boxes.shape == (2, 12 * 8 + 6 * 4 + 3 * 2, 4) and logits.shape[-1] == 10
    assert torch.isfinite(boxes).all()


def test_rejected_steps_roll_back_double_and_stop_at_the_limit(tmp_path):
    data = load_dataset(write_synthetic_dataset(tmp_path / "d", 20, size=(96, 64)), TINY.input_size)
    model = DetectorNet(TINY)
    # A negative tolerance can never be met: every attempt is rolled back.
    config = PruneConfig(ratio=0.5, steps=2, tolerance=-1.0, finetune_epochs=1, finetune_limit=2, fps_threads=1)
    pruned, rows = prune_detector(model, data, config, TrainConfig(batch_size=8, threads=1), log=lambda s: None)
    assert [r["status"] for r in rows] == ["baseline", "rolled back", "rolled back"]
    assert [r["finetune_epochs"] for r in rows] == [0, 1, 2]
    assert rows[1]["parameters"] < rows[0]["parameters"]
    assert sum(p.numel() for p in pruned.parameters()) == rows[0]["parameters"]  # back to the last accepted model
    assert "rolled back" in format_table(rows)


def test_accepted_steps_reach_the_target_ratio(tmp_path):
    data = load_dataset(write_synthetic_dataset(tmp_path / "d", 20, size=(96, 64)), TINY.input_size)
    config = PruneConfig(ratio=0.5, steps=2, tolerance=1.0, finetune_epochs=1, finetune_limit=1, fps_threads=1)
    pruned, rows = prune_detector(DetectorNet(TINY), data, config, TrainConfig(batch_size=8, threads=1), log=lambda s: None)
    assert [(r["ratio"], r["status"]) for r in rows] == [(0.0, "baseline"), (0.25, "accepted"), (0.5, "accepted")]
    assert rows[2]["parameters"] < rows[1]["parameters"] < rows[0]["parameters"]
    assert sum(p.numel() for p in pruned.parameters()) == rows[2]["parameters"]
    assert pruned.stage4[0].conv.out_channels == 16
    assert all(r["FPS"] > 0 for r in rows)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA GPU")
def test_fine_tuning_on_cuda_leaves_the_pruned_network_on_the_cpu(tmp_path):
    data = load_dataset(write_synthetic_dataset(tmp_path / "d", 20, size=(96, 64)), TINY.input_size)
    config = PruneConfig(ratio=0.5, steps=1, tolerance=1.0, finetune_epochs=1, finetune_limit=1, fps_threads=1)
    pruned, rows = prune_detector(DetectorNet(TINY), data, config, TrainConfig(batch_size=8, threads=1, device="cuda"),
                                  log=lambda s: None)
    assert [r["status"] for r in rows] == ["baseline", "accepted"] and all(r["FPS"] > 0 for r in rows)
    assert all(t.device.type == "cpu" for t in pruned.state_dict().values())

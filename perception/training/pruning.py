"""Structured pruning of the category detector: the seed paper's Algorithm 2 with torch-pruning.

The target channel-pruning ratio R is reached in K equal steps (R/K, 2R/K, ...
of every prunable layer's original channels). One step:

1. build torch-pruning's dependency graph of the current (last accepted) model,
   rank the channel groups by their group L2 norm (``GroupMagnitudeImportance``
   driving ``GroupNormPruner``) and remove the weakest ones; the detection head
   (``DetectorNet.head``: both branches of every stride) is excluded, so only
   its input channels follow the neck;
2. fine-tune for E epochs;
3. accept the step if the validation mAP50 is within ``tolerance`` of the
   unpruned model's, else roll back to the last accepted model, double E and
   retry the same step; stop when E would exceed the fine-tuning limit.

Each attempt becomes one row of the Table-4-style report: ratio, parameters,
MACs, frames per second on this CPU (all attempts timed together at the end,
interleaved, so that the shared machine's load does not decide the ranking),
mAP50, accepted / rolled back.
"""
from __future__ import annotations

import copy
import time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
import torch
import torch_pruning as tp
from torch import nn

from perception.training.detector_training import DetectionData, TrainConfig, evaluate, train


@dataclass(frozen=True)
class PruneConfig:
    ratio: float = 0.8  # fraction of each prunable layer's channels removed at the end
    steps: int = 4  # K
    tolerance: float = 0.02  # largest accepted mAP50 drop from the unpruned model (0.02 = 2 points)
    finetune_epochs: int = 5  # E, doubled after a rollback
    finetune_limit: int = 20  # no attempt fine-tunes longer than this
    fps_threads: int = 1


def count_macs_and_params(model: nn.Module, input_size: tuple[int, int]) -> tuple[int, int]:
    example = torch.zeros(1, model.stem.conv.in_channels, input_size[1], input_size[0])
    macs, params = tp.utils.count_ops_and_params(model, example)
    return int(macs), int(params)


@torch.no_grad()
def measure_fps(models: list[nn.Module], input_size: tuple[int, int], threads: int = 1, rounds: int = 10, repeats: int = 10) -> list[float]:
    """Frames per second of each network alone (batch 1) on this CPU with ``threads`` threads.

    The CPU is shared, so the models are timed in interleaved rounds (each sees the
    same background load) and the 10th-percentile latency is used: the least
    disturbed runs, comparable between models.
    """
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    modes = [m.training for m in models]
    x = torch.rand(1, models[0].stem.conv.in_channels, input_size[1], input_size[0])
    times: list[list[float]] = [[] for _ in models]
    try:
        for m in models:
            m.eval()
            for _ in range(3):
                m(x)
        for _ in range(rounds):
            for m, samples in zip(models, times):
                for _ in range(repeats):
                    t0 = time.perf_counter()
                    m(x)
                    samples.append(time.perf_counter() - t0)
    finally:
        torch.set_num_threads(previous)
        for m, mode in zip(models, modes):
            m.train(mode)
    return [float(1.0 / np.percentile(samples, 10)) for samples in times]


def prune_step(model: nn.Module, input_size: tuple[int, int], done_ratio: float, target_ratio: float) -> nn.Module:
    """Prune ``model`` in place from ``done_ratio`` to ``target_ratio`` of the original channels removed."""
    step_ratio = 1.0 - (1.0 - target_ratio) / (1.0 - done_ratio)
    for p in model.parameters():  # torch-pruning leaves frozen parameters alone; an EMA copy is frozen
        p.requires_grad_(True)
    example = torch.zeros(1, model.stem.conv.in_channels, input_size[1], input_size[0])
    pruner = tp.pruner.GroupNormPruner(
        model,
        example,
        importance=tp.importance.GroupMagnitudeImportance(p=2),
        pruning_ratio=step_ratio,
        ignored_layers=[model.head],
    )
    pruner.step()
    return model


def _row(step, ratio, model, input_size, metrics, epochs, status) -> dict:
    macs, params = count_macs_and_params(model, input_size)
    return {
        "step": step,
        "ratio": round(ratio, 4),
        "parameters": params,
        "MACs": macs,
        "mAP50": round(metrics["mAP50"], 4),
        "mAP50-95": round(metrics["mAP50-95"], 4),
        "finetune_epochs": epochs,
        "status": status,
    }


def prune_detector(
    model: nn.Module,
    data: DetectionData,
    config: PruneConfig,
    finetune: TrainConfig,
    log: Callable[[str], None] = print,
    log_file=None,
) -> tuple[nn.Module, list[dict]]:
    """Algorithm 2. Returns (the last accepted model, the report rows); row 0 is the unpruned model."""
    model = copy.deepcopy(model).eval()
    base = evaluate(model, data, "val")
    rows = [_row(0, 0.0, model, data.input_size, base, 0, "baseline")]
    timed = [model]  # every attempt's network, timed together at the end
    log(f"baseline: {rows[0]}")
    accepted, accepted_ratio = model, 0.0
    step, epochs = 1, config.finetune_epochs
    while step <= config.steps:
        target = config.ratio * step / config.steps
        candidate = prune_step(copy.deepcopy(accepted).train(), data.input_size, accepted_ratio, target)
        log(f"step {step}/{config.steps}: pruned to ratio {target:.2f}, {sum(p.numel() for p in candidate.parameters())} parameters; fine-tuning {epochs} epochs")
        candidate, _ = train(candidate, data, replace(finetune, epochs=epochs), log=log, log_file=log_file)
        # Fine-tuning may run on a GPU; the next step's pruning, the acceptance (against the baseline's
        # CPU mAP), the counts and the timing see the network on the CPU, where the executive runs it.
        candidate = candidate.cpu()
        metrics = evaluate(candidate, data, "val")
        ok = base["mAP50"] - metrics["mAP50"] <= config.tolerance
        rows.append(_row(step, target, candidate, data.input_size, metrics, epochs, "accepted" if ok else "rolled back"))
        timed.append(candidate)
        log(f"step {step}: {rows[-1]}")
        if ok:
            accepted, accepted_ratio = candidate, target
            step, epochs = step + 1, config.finetune_epochs
        elif epochs * 2 > config.finetune_limit:
            log(f"step {step}: fine-tuning limit {config.finetune_limit} epochs reached; keeping ratio {accepted_ratio:.2f}")
            break
        else:
            epochs *= 2
    for row, fps in zip(rows, measure_fps(timed, data.input_size, config.fps_threads)):
        row["FPS"] = round(fps, 1)
    return accepted.eval(), rows


def format_table(rows: list[dict]) -> str:
    """The report as a Markdown table (the paper's Table 4 columns, plus mAP50-95 and fine-tuning epochs)."""
    lines = [
        "| step | ratio | parameters | MACs (M) | FPS (CPU) | mAP50 | mAP50-95 | fine-tune epochs | status |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['step']} | {r['ratio']:.2f} | {r['parameters']:,} | {r['MACs'] / 1e6:.1f} | {r['FPS']:.1f} | "
            f"{r['mAP50']:.3f} | {r['mAP50-95']:.3f} | {r['finetune_epochs']} | {r['status']} |"
        )
    return "\n".join(lines)

"""Training runs on ``TrainConfig.device``; what it writes is read on the CPU-only executive."""
from __future__ import annotations

import torch


def on_cpu(obj):
    """``obj`` (a checkpoint: dicts, lists and tuples of tensors and plain values) with every tensor on the CPU.

    The containers are new, so an optimizer's live state is never moved; tensors already on the CPU are
    the same objects, so a CPU run's file is the one ``torch.save(obj)`` writes. A module state dict
    keeps its ``_metadata`` (the layers' versions ``load_state_dict`` reads).
    """
    if isinstance(obj, torch.Tensor):
        return obj.cpu()
    if isinstance(obj, dict):
        moved = type(obj)((key, on_cpu(value)) for key, value in obj.items())
        if hasattr(obj, "_metadata"):
            moved._metadata = obj._metadata
        return moved
    if isinstance(obj, (list, tuple)):
        return type(obj)(on_cpu(value) for value in obj)
    return obj

"""Render the shape classifier's crops from the simulation and train it (``executive train-shapes``).

Scene i is scene type ``SCENES[i % 3]`` holding category ``CATEGORIES[i % 10]``, built from scene seed
``seed * 100000 + i`` in the randomised world (shape variants, random colours, textures, table, light,
camera) for three scenes in four and in the plain world for the fourth, seen by the noisy sensor the
executive sees. Every scene gives two kinds of crops (``perception.shape.shape_crop``):

- the segmenter's objects (``Segmenter.objects``), the masks category mode will classify: a mask that
  covers one category object's visible pixels with IoU > ``MATCH_IOU`` is that category, any other
  (a random shape, two objects in one mask, a piece of one) is ``OTHER``. (The search's pairs and neck
  pieces are left out: with their crops added the classifier found fewer targets on the tuning seeds,
  docs/results.md, "Thin rings and necks".)
- every object's own visible pixels from the renderer (category or ``OTHER``), the masks a perfect
  segmenter would give.

Default seeds (9 -> scenes 900000...) are apart from every evaluation's and the detector's. A data folder
holds one ``crops.I-of-N.npz`` per shard (crops as float16, labels, scene seeds); training reads them all,
holds out every tenth scene for validation, and augments each crop by a flip of either axis (the long
axis has no sign) and a small turn (round objects have no long axis).
"""
from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch import nn

from perception.detector import CATEGORIES
from perception.training.detector_data import render_seeded
from perception.shape import CLASSES, OTHER, ShapeNet, save_weights, shape_crop

SCENES = ("single", "cluttered", "stacked")
MATCH_IOU = 0.5
MIN_PIXELS = 150  # visible camera pixels for a renderer mask to be a sample (as the detector's boxes)


def scene_of(i: int, seed: int) -> tuple[str, str, str, int]:
    """(world, scene type, category, scene seed) of scene ``i`` of a data set."""
    return ("plain" if i % 4 == 3 else "randomised"), SCENES[i % 3], CATEGORIES[i % 10], seed * 100000 + i


def label_masks(masks: list[np.ndarray], segmentation: np.ndarray, objects) -> list[int]:
    """Class index of each mask: the category of the object it covers with IoU > MATCH_IOU (one object at most:
    a mask of two equal objects has 0.5 with each), else OTHER."""
    truths = [(segmentation == obj.id, CLASSES.index(obj.category)) for obj in objects if obj.category in CATEGORIES]
    labels = []
    for mask in masks:
        label = CLASSES.index(OTHER)
        for truth, category in truths:
            if (mask & truth).sum() / (mask | truth).sum() > MATCH_IOU:
                label = category
        labels.append(label)
    return labels


def render_crops(folder: str | Path, n_scenes: int, seed: int = 9, shard: tuple[int, int] = (0, 1),
                 log: Callable[[str], None] = print) -> Path:
    """Render scenes shard[0], shard[0] + shard[1], ... of ``n_scenes`` into ``folder/crops.I-of-N.npz``."""
    from hardware.errors import SceneError
    from hardware.sim import SimWorkcell
    from perception.segmentation import Segmenter

    segmenter = Segmenter()
    crops, labels, seeds = [], [], []
    started = time.perf_counter()
    for i in range(shard[0], n_scenes, shard[1]):
        world, scene, category, scene_seed = scene_of(i, seed)
        try:
            # A scene reseeded for stability keeps its own seed here: the validation split is by scene.
            frame, segmentation, objects, _ = render_seeded(SimWorkcell, scene, scene_seed, category, world, depth_noise=True)
        except SceneError:
            continue
        found = [m.mask for m in segmenter.objects(frame)]
        visible = [(segmentation == o.id, o.category) for o in objects]
        rendered = [(mask, CLASSES.index(c if c in CATEGORIES else OTHER)) for mask, c in visible if mask.sum() >= MIN_PIXELS]
        for mask, label in list(zip(found, label_masks(found, segmentation, objects))) + rendered:
            crops.append(shape_crop(frame, mask).astype(np.float16))
            labels.append(label)
            seeds.append(scene_seed)
        done = (i - shard[0]) // shard[1] + 1
        if done % 50 == 0:
            log(f"shard {shard[0]}/{shard[1]}: {done} scenes, {len(crops)} crops, {time.perf_counter() - started:.0f} s")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"crops.{shard[0]}-of-{shard[1]}.npz"
    np.savez_compressed(path, crops=np.stack(crops), labels=np.array(labels, np.int64), seeds=np.array(seeds, np.int64),
                        meta=json.dumps({"n_scenes": n_scenes, "seed": seed, "shard": list(shard)}))
    log(f"wrote {path}: {len(crops)} crops from {len(set(seeds))} scenes")
    return path


def load_crops(folders: list[Path]) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """All crops (float32), labels and scene seeds of the shards in ``folders``, and the command that renders each."""
    paths = [p for folder in folders for p in sorted(Path(folder).glob("crops.*.npz"))]
    if not paths:
        raise FileNotFoundError(f"no crops.*.npz in {', '.join(map(str, folders))}: render them with --generate")
    parts = [np.load(p) for p in paths]
    commands = []
    for path, part in zip(paths, parts):
        meta = json.loads(str(part["meta"]))
        commands.append(f"executive train-shapes --generate {meta['n_scenes']} --seed {meta['seed']} "
                        f"--shard {meta['shard'][0]}/{meta['shard'][1]} --data {path.parent}")
    return (np.concatenate([p["crops"] for p in parts]).astype(np.float32), np.concatenate([p["labels"] for p in parts]),
            np.concatenate([p["seeds"] for p in parts]), commands)


@dataclass(frozen=True)
class ShapeTrainConfig:
    epochs: int = 30
    batch_size: int = 128
    lr: float = 2e-3
    weight_decay: float = 1e-4
    seed: int = 0
    device: str = "cpu"


def augment(batch: torch.Tensor, rng: np.random.Generator) -> torch.Tensor:
    """Flip rows and/or columns at random and turn by up to 15 degrees about the crop's centre."""
    out = batch.clone()
    flips = rng.random((len(out), 2)) < 0.5
    for k, (rows, cols) in enumerate(flips):
        dims = [d for d, f in ((1, rows), (2, cols)) if f]
        if dims:
            out[k] = torch.flip(out[k], dims)
    theta = torch.from_numpy(rng.uniform(-np.pi / 12, np.pi / 12, len(out))).float()
    affine = torch.zeros(len(out), 2, 3)
    affine[:, 0, 0], affine[:, 0, 1] = torch.cos(theta), -torch.sin(theta)
    affine[:, 1, 0], affine[:, 1, 1] = torch.sin(theta), torch.cos(theta)
    grid = nn.functional.affine_grid(affine.to(out.device), list(out.shape), align_corners=False)
    return nn.functional.grid_sample(out, grid, align_corners=False)


def train(crops: np.ndarray, labels: np.ndarray, seeds: np.ndarray, config: ShapeTrainConfig,
          log: Callable[[str], None] = print) -> tuple[ShapeNet, dict]:
    """The trained network and its validation figures (every tenth scene held out)."""
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    val = (seeds % 10) == 0
    x_train, y_train = torch.from_numpy(crops[~val]), torch.from_numpy(labels[~val])
    x_val, y_val = torch.from_numpy(crops[val]).to(config.device), torch.from_numpy(labels[val]).to(config.device)
    model = ShapeNet().to(config.device)
    # Classes are not equally common (OTHER gathers every random shape and bad mask): weigh them evenly.
    counts = np.bincount(labels[~val], minlength=len(CLASSES)).astype(np.float64)
    weights = torch.tensor(counts.sum() / np.maximum(counts, 1) / len(CLASSES), dtype=torch.float32, device=config.device)
    loss_fn = nn.CrossEntropyLoss(weight=weights, label_smoothing=0.05)
    optimiser = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    steps = config.epochs * int(np.ceil(len(x_train) / config.batch_size))
    schedule = torch.optim.lr_scheduler.OneCycleLR(optimiser, max_lr=config.lr, total_steps=steps)
    history = []
    for epoch in range(config.epochs):
        model.train()
        order = torch.from_numpy(rng.permutation(len(x_train)))
        total = 0.0
        for start in range(0, len(order), config.batch_size):
            index = order[start : start + config.batch_size]
            batch = augment(x_train[index].to(config.device), rng)
            loss = loss_fn(model(batch), y_train[index].to(config.device))
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
            total += loss.item() * len(index)
        accuracy = validation_accuracy(model, x_val, y_val)
        history.append({"epoch": epoch + 1, "loss": total / len(x_train), "val_accuracy": accuracy})
        log(f"epoch {epoch + 1}/{config.epochs}: loss {total / len(x_train):.3f}, validation accuracy {accuracy:.3f}")
    model.eval().cpu()
    return model, {"train_crops": int((~val).sum()), "val_crops": int(val.sum()), "history": history,
                   "val_accuracy": history[-1]["val_accuracy"] if history else None, "class_counts": counts.astype(int).tolist()}


@torch.no_grad()
def validation_accuracy(model: ShapeNet, x: torch.Tensor, y: torch.Tensor) -> float:
    model.eval()
    if not len(x):
        return float("nan")
    predicted = torch.cat([model(x[k : k + 512]).argmax(dim=1) for k in range(0, len(x), 512)])
    return float((predicted == y).float().mean())


def train_and_save(folders: list[Path], out: Path, config: ShapeTrainConfig, command: str,
                   log: Callable[[str], None] = print) -> dict:
    crops, labels, seeds, renders = load_crops(folders)
    log(f"{len(crops)} crops from {len(set(seeds.tolist()))} scenes")
    model, figures = train(crops, labels, seeds, config, log)
    metadata = {"commands": renders + [command], "data": [str(f) for f in folders], "train": asdict(config), **figures}
    save_weights(model, out, metadata)
    log(f"wrote {out} ({metadata.get('val_accuracy')} validation accuracy)")
    return metadata


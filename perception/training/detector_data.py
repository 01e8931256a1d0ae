"""Render the detector's training set from the simulation.

Like the seed paper's set (1002 images at about 300x300, 4615 instances,
70/10/20 split), the images show cluttered and stacked arrangements of the
ten categories, seen by the robot's top-down camera. Boxes come from the
renderer's ground-truth segmentation (the visible pixels of each object), so
they are exact; random shapes in the scenes are not a class and stay
unlabelled (the detector learns to ignore them). Objects with fewer than
``min_pixels`` visible pixels (almost hidden under others) are not labelled.

The set is deterministic from its seed: image i is scene type
``scenes[i % len(scenes)]`` built with seed ``seed * 100000 + i``; the split
is a seeded permutation. With ``per_category``, image i's scene holds an
object of category ``CATEGORIES[i % 10]`` as the evaluation's scenes do (in a
stacked scene it is the first object laid on a support): a set that shows
every category on top of another as often as the others, where the mixed
scenes show the rarest (horse) on a support least. With ``world="randomised"``
every image's scene holds its objects in shape variants and is seen in its own
``WorldVariation`` (drawn from its scene seed): random colours and textures,
table, light and camera pose, so that the detector has to learn the
categories' shapes rather than one toy's. With ``heights`` every image also
gets its height channel (``perception.detector.height_image``) from the depth of
the sensor the executive sees (noise and faults on). Output folder (outside git):

    dataset.json        format, classes, image size, generator parameters,
                        per image {file, scene, seed, boxes [[u0, v0, u1, v1]], labels}, splits
    images/NNNNN.png    RGB, resized from the camera resolution to ``image_size``
    heights/NNNNN.png   with ``heights``: the height channel at ``image_size`` (uint8, mm above the table)
"""
from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import cv2
import numpy as np

from perception.detector import CATEGORIES, height_image

DATA_FORMAT = "grasp-executive-detector-data/1"
RESEED_ATTEMPTS = 5
RESEED_STRIDE = 1_000_003  # derived seeds stay clear of the seeds of other images


@dataclass(frozen=True)
class RenderConfig:
    n_images: int = 1002
    seed: int = 0
    scenes: tuple[str, ...] = ("cluttered", "stacked")
    image_size: tuple[int, int] = (320, 240)  # (width, height): half the default camera's 640x480
    min_pixels: int = 150  # visible pixels at camera resolution for an object to be labelled
    split: tuple[float, float, float] = (0.7, 0.1, 0.2)
    per_category: bool = False  # image i holds category CATEGORIES[i % 10]
    world: str = "plain"  # "randomised": shape variants, each image in the WorldVariation of its scene seed (hardware.sim.randomised)
    heights: bool = False  # also write each image's height channel


def boxes_from_segmentation(segmentation: np.ndarray, objects, min_pixels: int) -> tuple[list[list[float]], list[int]]:
    """Tight boxes (u0, v0, u1, v1), exclusive right/bottom edge, of the visible pixels of each category object."""
    boxes, labels = [], []
    for obj in objects:
        if obj.category not in CATEGORIES:
            continue
        rows, cols = np.nonzero(segmentation == obj.id)
        if len(rows) < min_pixels:
            continue
        boxes.append([float(cols.min()), float(rows.min()), float(cols.max() + 1), float(rows.max() + 1)])
        labels.append(CATEGORIES.index(obj.category))
    return boxes, labels


def render_seeded(workcell_class, scene: str, seed: int, category: str | None = None, world: str = "plain",
                  depth_noise: bool = False):
    """(frame, segmentation, objects, seed used) of scene ``scene`` built from ``seed``: a seed without a stable
    arrangement moves on to a derived one (``RESEED_STRIDE`` apart, ``RESEED_ATTEMPTS`` in all)."""
    from hardware.errors import SceneError
    from hardware.sim.randomised import world_scene

    for attempt in range(RESEED_ATTEMPTS):
        scene_seed = seed + attempt * RESEED_STRIDE
        try:
            spec, variation = world_scene(world, scene, scene_seed, category=category)
            with workcell_class(scene=spec, seed=scene_seed, depth_noise=depth_noise, variation=variation) as cell:
                return cell.robot.camera.capture(), cell.segmentation(), cell.objects, scene_seed
        except SceneError:
            continue
    raise SceneError(f"scene '{scene}': no stable arrangement for seed {seed} or {RESEED_ATTEMPTS - 1} derived seeds")


def _render_scene(workcell_class, scene: str, seed: int, min_pixels: int, category: str | None = None,
                  world: str = "plain", depth_noise: bool = False):
    """(frame, boxes, labels, seed used) of ``render_seeded``'s scene."""
    frame, segmentation, objects, scene_seed = render_seeded(workcell_class, scene, seed, category, world, depth_noise)
    boxes, labels = boxes_from_segmentation(segmentation, objects, min_pixels)
    return frame, boxes, labels, scene_seed


def split_indices(n: int, fractions: tuple[float, float, float], seed: int) -> dict[str, list[int]]:
    order = np.random.default_rng(seed).permutation(n)
    n_train = int(round(fractions[0] * n))
    n_val = int(round(fractions[1] * n))
    return {
        "train": sorted(int(i) for i in order[:n_train]),
        "val": sorted(int(i) for i in order[n_train : n_train + n_val]),
        "test": sorted(int(i) for i in order[n_train + n_val :]),
    }


def render_dataset(folder: str | Path, config: RenderConfig = RenderConfig(), log: Callable[[str], None] = print,
                   command: str | None = None, shard: tuple[int, int] = (0, 1)) -> dict | None:
    """Render ``config.n_images`` scenes into ``folder``; resumes if the folder already holds some of them.

    ``command`` (the command line that asked for it) is recorded in the index for the weights' metadata.
    ``shard=(i, n)`` renders only images i, i + n, ... and writes no index (returns None): run the n shards
    side by side (processes, Ray tasks), then once without a shard, which finds their images and writes it.
    Each shard keeps its own journal (``partial.I-of-N.jsonl``), so shards never write into one file.
    """
    from hardware.sim import SimWorkcell  # pybullet only when rendering

    folder = Path(folder)
    (folder / "images").mkdir(parents=True, exist_ok=True)
    if config.heights:
        (folder / "heights").mkdir(exist_ok=True)
    journal = folder / ("partial.jsonl" if shard[1] == 1 else f"partial.{shard[0]}-of-{shard[1]}.jsonl")
    done = {}
    # A shard needs only its own images (and those of an unsharded run); the indexing pass needs every shard's.
    journals = sorted(folder.glob("partial*.jsonl")) if shard[1] == 1 else [folder / "partial.jsonl", journal]
    for partial in (j for j in journals if j.is_file()):
        for line in partial.read_text().splitlines():
            entry = json.loads(line)
            if (folder / entry["file"]).is_file():
                done[entry["index"]] = entry
    with open(journal, "a") as out:
        for i in range(config.n_images):
            if i in done or i % shard[1] != shard[0]:
                continue
            scene = config.scenes[i % len(config.scenes)]
            category = CATEGORIES[i % len(CATEGORIES)] if config.per_category else None
            frame, boxes, labels, scene_seed = _render_scene(SimWorkcell, scene, config.seed * 100000 + i, config.min_pixels, category,
                                                            config.world, depth_noise=config.heights)
            h, w = frame.rgb.shape[:2]
            sx, sy = config.image_size[0] / w, config.image_size[1] / h
            image = cv2.resize(frame.rgb, config.image_size, interpolation=cv2.INTER_AREA)
            name = f"images/{i:05d}.png"
            cv2.imwrite(str(folder / name), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
            entry = {
                "index": i, "file": name, "scene": scene, "seed": scene_seed, "camera_size": [w, h],
                "boxes": [[b[0] * sx, b[1] * sy, b[2] * sx, b[3] * sy] for b in boxes], "labels": labels,
            }
            if config.heights:
                entry["height_file"] = f"heights/{i:05d}.png"
                cv2.imwrite(str(folder / entry["height_file"]), height_image(frame.depth, frame.K, frame.T_base_camera, config.image_size))
            out.write(json.dumps(entry) + "\n")
            out.flush()
            done[i] = entry
            if (i + 1) % 25 == 0:
                log(f"rendered {i + 1}/{config.n_images} images")
    if shard[1] > 1:
        return None
    entries = [done[i] for i in range(config.n_images)]
    w, h = entries[0].get("camera_size", (640, 480))  # folders rendered before camera_size was recorded: the default
    instances = np.bincount([k for e in entries for k in e["labels"]], minlength=len(CATEGORIES))
    index = {
        "format": DATA_FORMAT,
        "classes": list(CATEGORIES),
        "image_size": list(config.image_size),
        "generator": {**asdict(config), "camera_size": [w, h], "instances": int(instances.sum()),
                      "instances_per_class": dict(zip(CATEGORIES, instances.tolist()))},
        "images": entries,
        "splits": split_indices(config.n_images, config.split, config.seed),
    }
    if command:
        index["command"] = command
    (folder / "dataset.json").write_text(json.dumps(index))
    log(f"wrote {folder / 'dataset.json'}: {config.n_images} images, {int(instances.sum())} instances")
    return index

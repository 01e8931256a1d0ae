"""Test double for the rendered detector data set: coloured rectangles and discs, one colour per class."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from perception.detector import CATEGORIES
from perception.training.detector_training import DATA_FORMAT

COLOURS = [(230, 25, 75), (60, 180, 75), (255, 225, 25), (0, 130, 200), (245, 130, 48),
           (145, 30, 180), (70, 240, 240), (240, 50, 230), (128, 128, 0), (0, 0, 128)]


def write_synthetic_dataset(folder: Path, n_images: int, size=(160, 128), seed: int = 0, max_objects: int = 4) -> Path:
    """A data folder in perception.training.detector_data's format with non-overlapping coloured shapes."""
    rng = np.random.default_rng(seed)
    (folder / "images").mkdir(parents=True, exist_ok=True)
    w, h = size
    entries = []
    for i in range(n_images):
        img = np.full((h, w, 3), (200, 190, 170), np.uint8)
        boxes, labels = [], []
        for _ in range(rng.integers(1, max_objects + 1)):
            bw, bh = rng.integers(14, 40, 2)
            x0, y0 = rng.integers(0, w - bw), rng.integers(0, h - bh)
            box = [float(x0), float(y0), float(x0 + bw), float(y0 + bh)]
            if any(not (box[2] < b[0] or b[2] < box[0] or box[3] < b[1] or b[3] < box[1]) for b in boxes):
                continue
            k = int(rng.integers(0, len(CATEGORIES)))
            colour = tuple(int(c) for c in COLOURS[k])
            if k % 2:
                cv2.ellipse(img, (int(x0 + bw / 2), int(y0 + bh / 2)), (int(bw / 2), int(bh / 2)), 0, 0, 360, colour, -1)
            else:
                cv2.rectangle(img, (int(x0), int(y0)), (int(x0 + bw - 1), int(y0 + bh - 1)), colour, -1)
            boxes.append(box)
            labels.append(k)
        name = f"images/{i:05d}.png"
        cv2.imwrite(str(folder / name), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        entries.append({"file": name, "boxes": boxes, "labels": labels})
    n_train = int(0.7 * n_images)
    n_val = int(0.1 * n_images)
    ids = list(range(n_images))
    index = {
        "format": DATA_FORMAT,
        "classes": list(CATEGORIES),
        "image_size": [w, h],
        "images": entries,
        "splits": {"train": ids[:n_train], "val": ids[n_train : n_train + n_val], "test": ids[n_train + n_val :]},
    }
    (folder / "dataset.json").write_text(json.dumps(index))
    return folder

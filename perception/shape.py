"""Shape classifier: which of the ten categories an object's mask is, from its 3-D shape alone.

The detector reads colour, and a banana of any colour is still a banana (docs/results.md, "The detector
in the randomised world": recall 4 % when the objects take random colours). The classifier sees no colour:
its input is the object's *shape crop*, the mask and the height of every mask pixel above the mask's foot,
resampled to a fixed metric grid (``CROP_CELLS`` cells of ``CELL_M`` metres) centred on the mask and turned
so that the mask's long axis lies along the grid's rows. Sizes are in metres whatever the camera's
distance and field of view, so the crop of one object looks alike under every camera of the randomised
world.

The network is a four-stage strided CNN with one linear layer; its classes are the detector's
categories and ``OTHER`` (anything else: pybullet's random shapes, a mask that holds two objects or only
a piece of one). It is trained on masks the segmenter cuts from rendered scenes
(``perception.training.shape_training``, ``executive train-shapes``); category mode asks it about the
detector's box and about every object the segmenter finds (``perception.category``).
"""
from __future__ import annotations

import json
import pickle
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn

from hardware.types import RGBDFrame
from perception.detector import CATEGORIES
from perception.errors import PerceptionError, PerceptionReason
from perception.folding import fold_batchnorm
from perception.lift import heights_above_table
from perception.pixels import mask_pixels
from perception.training.devices import on_cpu

OTHER = "other"
CLASSES = CATEGORIES + (OTHER,)
CROP_CELLS = 64
CELL_M = 0.004  # 64 cells of 4 mm: 25.6 cm, the longest toy with room around it
FOOT_RING_PX = 6  # camera pixels around the mask that show what the object stands on
HEIGHT_SCALE = 10.0  # network units per metre of height: a 10 cm tall object reads 1
MAX_HEIGHT_M = 0.3  # heights the network reads are capped here: 99.9 % of the category crops stand below 0.16 m
DEFAULT_WEIGHTS = Path(__file__).resolve().parent / "weights" / "shapes.pt"
WEIGHTS_FORMAT = "grasp-executive-shapes/1"


def shape_crop(frame: RGBDFrame, mask: np.ndarray) -> np.ndarray:
    """(2, CROP_CELLS, CROP_CELLS) float32: the mask and its heights (``HEIGHT_SCALE`` per metre) on the metric
    grid centred on the mask's centroid, the mask's long axis along the rows."""
    mask = np.asarray(mask, dtype=bool)
    vs, us = mask_pixels(mask)
    if us.size < 3:
        return np.zeros((2, CROP_CELLS, CROP_CELLS), np.float32)
    rows, cols = mask.shape
    u0, v0 = max(int(us.min()) - FOOT_RING_PX, 0), max(int(vs.min()) - FOOT_RING_PX, 0)
    u1, v1 = min(int(us.max()) + 1 + FOOT_RING_PX, cols), min(int(vs.max()) + 1 + FOOT_RING_PX, rows)
    depth = np.asarray(frame.depth[v0:v1, u0:u1], dtype=np.float32)
    K = np.array(frame.K, dtype=np.float64)
    K[0, 2] -= u0
    K[1, 2] -= v0
    window = mask[v0:v1, u0:u1]
    height = heights_above_table(depth, K, np.asarray(frame.T_base_camera, dtype=np.float64))
    seen = window & np.isfinite(height)
    # Heights from the object's foot, what it stands on (the table, or a box under it) as the pixels around
    # the mask show it: a toy lying on a box is the same toy as one on the table. The lower of them, since
    # a neighbour may fill part of the ring, and never above the object's own lowest pixels.
    ring = (cv2.dilate(window.astype(np.uint8), np.ones((2 * FOOT_RING_PX + 1,) * 2, np.uint8)) > 0) & ~window
    ring &= np.isfinite(height)
    foot = float(np.percentile(height[ring], 20)) if ring.any() else 0.0
    if seen.any():
        foot = min(foot, float(np.percentile(height[seen], 5)))
    height = np.where(seen, np.maximum(height - max(foot, 0.0), 0.0), 0.0).astype(np.float32)
    z = float(np.nanmedian(np.where(window & (depth > 0), depth, np.nan))) if np.any(window & (depth > 0)) else 1.0
    px_per_cell = frame.K[0][0] / max(z, 0.05) * CELL_M
    # The long axis from the mask's second moments; its sign is arbitrary, so training flips the crops.
    x, y = us - us.mean(), vs - vs.mean()
    angle = 0.5 * np.arctan2(2.0 * np.mean(x * y), np.mean(x * x) - np.mean(y * y))
    c, s = np.cos(angle) * px_per_cell, np.sin(angle) * px_per_cell
    cu, cv = us.mean() - u0, vs.mean() - v0  # the centroid in window pixels
    half = CROP_CELLS / 2.0
    # Grid cell (a, b) (column, row) samples window pixel centre + R(angle) (a - half, b - half) * px_per_cell.
    to_window = np.array([[c, -s, cu - half * (c - s)], [s, c, cv - half * (s + c)]], dtype=np.float64)
    size = (CROP_CELLS, CROP_CELLS)
    flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
    inside = cv2.warpAffine(window.astype(np.float32), to_window, size, flags=flags)
    heights = cv2.warpAffine(height, to_window, size, flags=flags)
    return np.stack([inside, heights * HEIGHT_SCALE]).astype(np.float32)


class ShapeNet(nn.Module):
    """(B, 2, 64, 64) shape crops -> (B, classes) logits."""

    def __init__(self, num_classes: int = len(CLASSES), widths: tuple[int, ...] = (16, 32, 64, 64)):
        super().__init__()
        layers, c_in = [], 2
        for c_out in widths:
            layers += [nn.Conv2d(c_in, c_out, 3, stride=2, padding=1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True),
                       nn.Conv2d(c_out, c_out, 3, padding=1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True)]
            c_in = c_out
        self.features = nn.Sequential(*layers)
        self.classify = nn.Sequential(nn.Flatten(), nn.Dropout(0.2), nn.Linear(c_in * (CROP_CELLS >> len(widths)) ** 2, num_classes))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # Masks at the image's lower edge, where the arm stands, read 0.5-0.7 m; uncapped, those few crops set
        # the first BatchNorm's statistics, and validation accuracy swung by 5-12 points between the last
        # epochs of a training at a learning rate near zero.
        x = torch.cat([x[:, :1], x[:, 1:].clamp(max=MAX_HEIGHT_M * HEIGHT_SCALE)], dim=1)
        return self.classify(self.features(x))


def save_weights(model: ShapeNet, path: Path, metadata: dict) -> None:
    """Write ``path`` (the state dict) and ``path.with_suffix('.json')`` (classes, grid, how it was trained)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    metadata = dict(metadata, format=WEIGHTS_FORMAT, classes=list(CLASSES), crop_cells=CROP_CELLS, cell_m=CELL_M,
                    height_scale=HEIGHT_SCALE, parameters=int(sum(p.numel() for p in model.parameters())))
    torch.save({"format": WEIGHTS_FORMAT, "state_dict": on_cpu(model.state_dict())}, path)
    path.with_suffix(".json").write_text(json.dumps(metadata, indent=2) + "\n")


class ShapeClassifier:
    """``probabilities(frame, masks)`` -> (N, len(CLASSES)): how likely each mask is each category, or ``OTHER``."""

    def __init__(self, model: ShapeNet, metadata: dict | None = None):
        self.model = fold_batchnorm(model)
        self.metadata = metadata or {}

    @classmethod
    def load(cls, path: str | Path | None = None) -> "ShapeClassifier":
        """Load weights (None: the shipped perception/weights/shapes.pt) and check their metadata."""
        path = Path(path) if path is not None else DEFAULT_WEIGHTS
        meta_path = path.with_suffix(".json")
        if not path.is_file() or not meta_path.is_file():
            raise PerceptionError(PerceptionReason.MISSING_WEIGHTS, f"shape classifier weights {path} (and its .json) not found; "
                                                                    "restore the shipped file (git checkout perception/weights) or train one with `executive train-shapes`")
        try:
            metadata = json.loads(meta_path.read_text())
            state = torch.load(path, map_location="cpu", weights_only=True)
        except (OSError, ValueError, RuntimeError, EOFError, pickle.UnpicklingError) as exc:
            raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"shape classifier weights {path} could not be read ({type(exc).__name__}); "
                                                                "re-create them with `executive train-shapes`") from exc
        grid = (metadata.get("crop_cells"), metadata.get("cell_m"), metadata.get("height_scale"), metadata.get("classes"))
        if (not isinstance(state, dict) or state.get("format") != WEIGHTS_FORMAT
                or grid != (CROP_CELLS, CELL_M, HEIGHT_SCALE, list(CLASSES))):
            raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"{path} is not a {WEIGHTS_FORMAT} file for this crop grid and these "
                                                                "classes; re-create it with `executive train-shapes`")
        model = ShapeNet()
        try:
            model.load_state_dict(state["state_dict"])
        except RuntimeError as exc:
            raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"shape classifier weights {path} do not match the network "
                                                                f"({str(exc).splitlines()[0]})") from exc
        return cls(model, metadata)

    @torch.no_grad()
    def probabilities(self, frame: RGBDFrame, masks: list[np.ndarray], flips: bool = True) -> np.ndarray:
        """With ``flips``, the mean over the crop and its three flips: the long axis has no sign, and averaging
        the four views found 3 more of 228 targets under random colours and made 7 fewer false boxes on the
        tuning seeds. Without, the crop alone, in a third of the time."""
        if not masks:
            return np.zeros((0, len(CLASSES)), np.float32)
        crops = torch.from_numpy(np.stack([shape_crop(frame, m) for m in masks]))
        if not flips:
            return torch.softmax(self.model(crops), dim=1).numpy()
        views = torch.cat([crops, crops.flip(2), crops.flip(3), crops.flip(2, 3)])
        return torch.softmax(self.model(views), dim=1).reshape(4, len(masks), -1).mean(dim=0).numpy()

"""Category detector: a small YOLOv8-style single-stage detector in plain torch.

The seed paper finds objects of known categories with a (pruned) YOLOv8 and
uses the highest-confidence box of the requested category as the segmentation
prompt. No YOLOv8 weights can be had here, so this module defines its own
network, trained on rendered scenes (``perception.training.detector_training``):

- backbone: strided 3x3 conv stages with C2f-style blocks and an SPPF block;
- neck: a PAN (top-down then bottom-up fusion) giving features at strides 8, 16, 32;
- head: anchor-free and decoupled, per stride one classification branch
  (per-class logits) and one box branch (distances left, top, right, bottom
  from the cell centre, in input pixels).

C2f blocks use two 1x1 convs instead of one conv + ``chunk`` so that
torch-pruning's dependency graph can prune them (``perception.training.pruning``).

Inference: letterbox the RGB image into the network's input size (scaled,
padded at the right/bottom), decode every cell, keep scores above a threshold,
class-wise non-maximum suppression, map boxes back to camera pixels.

Weights whose metadata lists a fourth input channel, ``height_mm``, also see
every pixel's height above the table (``height_image``, from the frame's depth,
intrinsics and camera pose): the shape of what lies there whatever its colour,
which RGB alone leaves to be guessed when objects come in any colour.
"""
from __future__ import annotations

import json
import math
import pickle
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn

from hardware.types import RGBDFrame
from perception.errors import PerceptionError, PerceptionReason
from perception.folding import fold_batchnorm
from perception.lift import heights_above_table
from perception.training.devices import on_cpu

# The paper's ten object categories (same order as hardware.sim.CATEGORIES; the
# detector's class index is the position in this tuple).
CATEGORIES = ("horse", "crocodile", "turtle", "dinosaur", "banana", "mango", "lemon", "tape", "bottle", "box")

DEFAULT_WEIGHTS = Path(__file__).resolve().parent / "weights" / "detector.pt"
WEIGHTS_FORMAT = "grasp-executive-detector/1"
STRIDES = (8, 16, 32)
PAD_VALUE = 114  # grey padding of the letterbox, as YOLO uses
RGB_CHANNELS = ("R", "G", "B")
HEIGHT_CHANNEL = "height_mm"
HEIGHT_LEVEL_M = 0.001  # one uint8 level of the height channel: 0-255 mm covers a toy stacked on a box
# A category the user names is looked for down to this score (Detector.find): a target lying on another
# object often scores low, and a user names what is in view far more often than what is not (the price, a box
# for an absent category a little more often, is measured in docs/results.md). Weights metadata may set its
# own "search_threshold" (= the detection threshold: no search).
SEARCH_THRESHOLD = 0.1
# A cell's vote for a category (Detection.votes) is its share P(category) / (P(category) + P(likeliest other
# class) + VOTE_FLOOR): with the floor a cell sure of no class (the table, a part the network has not learnt)
# votes near 0, not an arbitrary share of two tiny probabilities.
VOTE_FLOOR = 0.01


@dataclass(frozen=True)
class Detection:
    """One detected object: box (u0, v0, u1, v1) in camera pixels, category name, confidence in [0, 1].

    ``votes``, set by ``Detector.find``: (A, 3) rows (u, v, p), every cell's centre in camera pixels and how
    sure it is of the category against every other class (``VOTE_FLOOR``). A loose box holds other objects
    too (the box a horse lies on); the votes on each object's pixels tell which one the category names
    (``BoxPrompt.votes``).
    """

    box: tuple[float, float, float, float]
    category: str
    confidence: float
    votes: np.ndarray | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class DetectorConfig:
    """Widths of the unpruned network; pruning changes the conv shapes, which are read back from the weights."""

    widths: tuple[int, int, int, int, int] = (16, 24, 48, 64, 96)  # stem, stride 4, 8, 16, 32
    head_width: int = 24
    input_size: tuple[int, int] = (256, 192)  # (width, height), multiples of 32: 0.4 x the 640x480 camera
    num_classes: int = len(CATEGORIES)
    channels: tuple[str, ...] = RGB_CHANNELS  # RGB_CHANNELS, or RGB_CHANNELS + (HEIGHT_CHANNEL,)


# ---------------------------------------------------------------- network


class Conv(nn.Module):
    """Conv2d + BatchNorm + SiLU."""

    def __init__(self, c_in: int, c_out: int, k: int = 3, s: int = 1):
        super().__init__()
        self.conv = nn.Conv2d(c_in, c_out, k, s, k // 2, bias=False)
        self.bn = nn.BatchNorm2d(c_out)
        self.act = nn.SiLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.bn(self.conv(x)))


class Bottleneck(nn.Module):
    """Two 3x3 convs with a residual connection."""

    def __init__(self, c: int):
        super().__init__()
        self.cv1 = Conv(c, c, 3)
        self.cv2 = Conv(c, c, 3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.cv2(self.cv1(x))


class C2f(nn.Module):
    """CSP block of YOLOv8: a pass-through half, a chain of bottlenecks on the other, every stage concatenated."""

    def __init__(self, c_in: int, c_out: int, n: int = 1):
        super().__init__()
        hidden = c_out // 2
        self.cv0 = Conv(c_in, hidden, 1)
        self.cv1 = Conv(c_in, hidden, 1)
        self.blocks = nn.ModuleList(Bottleneck(hidden) for _ in range(n))
        self.cv2 = Conv(hidden * (2 + n), c_out, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        parts = [self.cv0(x), self.cv1(x)]
        for block in self.blocks:
            parts.append(block(parts[-1]))
        return self.cv2(torch.cat(parts, 1))


class SPPF(nn.Module):
    """Spatial pyramid pooling (fast): three chained 5x5 max-pools, concatenated."""

    def __init__(self, c_in: int, c_out: int):
        super().__init__()
        hidden = c_in // 2
        self.cv1 = Conv(c_in, hidden, 1)
        self.pool = nn.MaxPool2d(5, 1, 2)
        self.cv2 = Conv(hidden * 4, c_out, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y0 = self.cv1(x)
        y1 = self.pool(y0)
        y2 = self.pool(y1)
        return self.cv2(torch.cat((y0, y1, y2, self.pool(y2)), 1))


class HeadLevel(nn.Module):
    """Decoupled head of one stride: box distances (4 channels) and class logits."""

    def __init__(self, c_in: int, width: int, num_classes: int):
        super().__init__()
        self.box = nn.Sequential(Conv(c_in, width, 3), Conv(width, width, 3), nn.Conv2d(width, 4, 1))
        self.cls = nn.Sequential(Conv(c_in, width, 3), Conv(width, width, 3), nn.Conv2d(width, num_classes, 1))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return self.box(x), self.cls(x)


class DetectorNet(nn.Module):
    """Backbone + PAN neck + decoupled anchor-free head.

    ``forward`` returns, per stride, (box_raw B x 4 x H x W, cls_logits B x C x H x W);
    ``flatten_outputs`` turns them into per-cell predictions.
    """

    def __init__(self, config: DetectorConfig = DetectorConfig()):
        super().__init__()
        c0, c1, c2, c3, c4 = config.widths
        self.stem = Conv(len(config.channels), c0, 3, 2)
        self.stage1 = nn.Sequential(Conv(c0, c1, 3, 2), C2f(c1, c1))
        self.stage2 = nn.Sequential(Conv(c1, c2, 3, 2), C2f(c2, c2))
        self.stage3 = nn.Sequential(Conv(c2, c3, 3, 2), C2f(c3, c3))
        self.stage4 = nn.Sequential(Conv(c3, c4, 3, 2), C2f(c4, c4), SPPF(c4, c4))
        self.up = nn.Upsample(scale_factor=2.0, mode="nearest")
        self.top_down4 = C2f(c4 + c3, c3)
        self.top_down3 = C2f(c3 + c2, c2)
        self.down3 = Conv(c2, c2, 3, 2)
        self.bottom_up4 = C2f(c2 + c3, c3)
        self.down4 = Conv(c3, c3, 3, 2)
        self.bottom_up5 = C2f(c3 + c4, c4)
        self.head = nn.ModuleList(HeadLevel(c, config.head_width, config.num_classes) for c in (c2, c3, c4))
        self._init_head_biases()

    def _init_head_biases(self) -> None:
        # Start with ~1% class probability (so the background does not swamp the
        # loss) and boxes of ~3 strides per side (so early assignments have overlap).
        for level in self.head:
            nn.init.constant_(level.cls[-1].bias, -math.log((1 - 0.01) / 0.01))
            nn.init.constant_(level.box[-1].bias, math.log(math.expm1(3.0)))

    def forward(self, x: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        p3 = self.stage2(self.stage1(self.stem(x)))
        p4 = self.stage3(p3)
        p5 = self.stage4(p4)
        n4 = self.top_down4(torch.cat((self.up(p5), p4), 1))
        o3 = self.top_down3(torch.cat((self.up(n4), p3), 1))
        o4 = self.bottom_up4(torch.cat((self.down3(o3), n4), 1))
        o5 = self.bottom_up5(torch.cat((self.down4(o4), p5), 1))
        return [level(f) for level, f in zip(self.head, (o3, o4, o5))]


def anchor_points(shapes: list[tuple[int, int]], strides=STRIDES,
                  device: torch.device | str = "cpu") -> tuple[torch.Tensor, torch.Tensor]:
    """Cell centres (A, 2) in input pixels (x, y) and the stride of each (A,), for feature maps of (H, W) shapes."""
    points, stride_of = [], []
    for (h, w), s in zip(shapes, strides):
        ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float32, device=device),
                                torch.arange(w, dtype=torch.float32, device=device), indexing="ij")
        points.append(torch.stack(((xs.reshape(-1) + 0.5) * s, (ys.reshape(-1) + 0.5) * s), 1))
        stride_of.append(torch.full((h * w,), float(s), device=device))
    return torch.cat(points), torch.cat(stride_of)


def flatten_outputs(outputs: list[tuple[torch.Tensor, torch.Tensor]]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Per-cell predictions from the raw network outputs.

    Returns boxes (B, A, 4) as (x0, y0, x1, y1) in input pixels, class logits (B, A, C),
    and the anchor points (A, 2).
    """
    shapes = [tuple(box.shape[2:]) for box, _ in outputs]
    points, stride_of = anchor_points(shapes, device=outputs[0][0].device)
    box_raw = torch.cat([box.flatten(2) for box, _ in outputs], 2).transpose(1, 2)
    logits = torch.cat([cls.flatten(2) for _, cls in outputs], 2).transpose(1, 2)
    distances = nn.functional.softplus(box_raw) * stride_of[None, :, None]
    boxes = torch.cat((points[None] - distances[..., :2], points[None] + distances[..., 2:]), 2)
    return boxes, logits, points


# ---------------------------------------------------------------- decoding and NMS


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of boxes (N, 4) and (M, 4) given as (x0, y0, x1, y1) -> (N, M)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(rb - lt, 0.0, None), axis=2)
    area_a = np.prod(np.clip(a[:, 2:] - a[:, :2], 0.0, None), axis=1)
    area_b = np.prod(np.clip(b[:, 2:] - b[:, :2], 0.0, None), axis=1)
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float) -> np.ndarray:
    """Greedy non-maximum suppression: indices of the kept boxes, highest score first."""
    order = np.argsort(-np.asarray(scores), kind="stable")
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    keep = []
    while order.size:
        best = order[0]
        keep.append(best)
        if order.size == 1:
            break
        overlap = box_iou(boxes[best : best + 1], boxes[order[1:]])[0]
        order = order[1:][overlap <= iou_threshold]
    return np.asarray(keep, dtype=np.int64)


def decode(
    boxes: np.ndarray,
    class_scores: np.ndarray,
    conf_threshold: float,
    iou_threshold: float,
    max_detections: int = 100,
    max_candidates: int = 1000,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-cell predictions of one image -> final (boxes (N, 4), scores (N,), class ids (N,)).

    boxes (A, 4) and class probabilities (A, C). Each cell votes for its best
    class only (as YOLOv8 does at deployment); NMS is done per class, so that
    touching objects of different categories both survive.
    """
    class_ids = np.argmax(class_scores, axis=1)
    scores = class_scores[np.arange(len(class_ids)), class_ids]
    candidates = np.nonzero(scores > conf_threshold)[0]
    candidates = candidates[np.argsort(-scores[candidates], kind="stable")[:max_candidates]]
    kept = []
    for c in np.unique(class_ids[candidates]):
        members = candidates[class_ids[candidates] == c]
        kept.extend(members[nms(boxes[members], scores[members], iou_threshold)])
    kept = np.asarray(kept, dtype=np.int64)
    kept = kept[np.argsort(-scores[kept], kind="stable")[:max_detections]]
    return boxes[kept].reshape(-1, 4), scores[kept], class_ids[kept]


# ---------------------------------------------------------------- pre-processing


def letterbox_size(shape: tuple[int, ...], input_size: tuple[int, int]) -> tuple[tuple[int, int], float]:
    """The (width, height) an image of ``shape`` (H, W, ...) is scaled to inside ``input_size``, and the scale."""
    in_w, in_h = input_size
    h, w = shape[:2]
    scale = min(in_w / w, in_h / h)
    return (max(1, round(w * scale)), max(1, round(h * scale))), scale


def letterbox(image: np.ndarray, input_size: tuple[int, int], pad: int = PAD_VALUE,
              interpolation: int | None = None) -> tuple[np.ndarray, float]:
    """Scale an HxW(xC) uint8 image to fit (width, height) keeping its aspect, pad right/bottom with ``pad``;
    returns (image, scale). ``interpolation`` defaults to area averaging down, linear up."""
    (new_w, new_h), scale = letterbox_size(image.shape, input_size)
    if interpolation is None:
        interpolation = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
    resized = cv2.resize(image, (new_w, new_h), interpolation=interpolation)
    out = np.full((input_size[1], input_size[0]) + image.shape[2:], pad, dtype=np.uint8)
    out[:new_h, :new_w] = resized.reshape(new_h, new_w, *image.shape[2:])
    return out, scale


def height_image(depth: np.ndarray, K: np.ndarray, T_base_camera: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """uint8 (h, w) at ``size`` (w, h): the height above the table plane (base z = 0) in ``HEIGHT_LEVEL_M``
    levels, 0 where the depth is missing, from the depth sampled at that size (nearest pixel, so no height is
    an average across an object's edge; and 16x fewer pixels than the camera's cost under a millisecond)."""
    depth = np.asarray(depth, dtype=np.float32)
    w, h = size
    sx, sy = w / depth.shape[1], h / depth.shape[0]
    small = cv2.resize(depth, (w, h), interpolation=cv2.INTER_NEAREST)
    K_small = np.array([[K[0, 0] * sx, 0.0, (K[0, 2] + 0.5) * sx - 0.5],
                        [0.0, K[1, 1] * sy, (K[1, 2] + 0.5) * sy - 0.5], [0.0, 0.0, 1.0]])
    heights = heights_above_table(small, K_small, T_base_camera)
    return np.clip(np.nan_to_num(heights / HEIGHT_LEVEL_M, nan=0.0), 0, 255).round().astype(np.uint8)


def model_input(frame: RGBDFrame, input_size: tuple[int, int], channels: tuple[str, ...] = RGB_CHANNELS) -> tuple[np.ndarray, float]:
    """The letterboxed network input of a frame (in_h, in_w, len(channels)) uint8, and its scale."""
    rgb = _rgb_of(frame)
    boxed, scale = letterbox(rgb, input_size)
    if tuple(channels) == RGB_CHANNELS:
        return boxed, scale
    depth = np.asarray(frame.depth)
    if depth.shape != rgb.shape[:2]:
        raise PerceptionError(PerceptionReason.BAD_FRAME, f"the detector's height channel needs depth of the RGB image's size "
                                                          f"{rgb.shape[:2]}, got {depth.shape}")
    (new_w, new_h), _ = letterbox_size(rgb.shape, input_size)
    height = np.zeros(boxed.shape[:2], np.uint8)  # the padding is table level
    height[:new_h, :new_w] = height_image(depth, frame.K, frame.T_base_camera, (new_w, new_h))
    return np.dstack((boxed, height)), scale


def to_tensor(images: np.ndarray) -> torch.Tensor:
    """uint8 (B, H, W, C) -> float (B, C, H, W) in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(images)).permute(0, 3, 1, 2).float().div_(255.0)


# ---------------------------------------------------------------- weights


def conform_to_state_dict(model: nn.Module, state_dict: dict[str, torch.Tensor]) -> None:
    """Reshape the convs and batch norms of ``model`` to the shapes stored in ``state_dict``.

    A pruned network has the same modules as the unpruned one with fewer channels;
    the channel counts are read from the weights instead of being stored separately.
    """
    for name, module in list(model.named_modules()):
        if isinstance(module, nn.Conv2d) and f"{name}.weight" in state_dict:
            out_c, in_c = state_dict[f"{name}.weight"].shape[:2]
            replacement = nn.Conv2d(
                in_c * module.groups, out_c, module.kernel_size, module.stride, module.padding,
                groups=module.groups, bias=module.bias is not None,
            )
        elif isinstance(module, nn.BatchNorm2d) and f"{name}.weight" in state_dict:
            replacement = nn.BatchNorm2d(state_dict[f"{name}.weight"].shape[0], eps=module.eps, momentum=module.momentum)
        else:
            continue
        parent_name, _, child = name.rpartition(".")
        parent = model.get_submodule(parent_name) if parent_name else model
        setattr(parent, child, replacement)


def save_weights(model: DetectorNet, path: Path, metadata: dict) -> None:
    """Write ``path`` (state dict + the fields needed to rebuild) and ``path.with_suffix('.json')`` (metadata)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    metadata = dict(metadata)
    metadata["format"] = WEIGHTS_FORMAT
    metadata["parameters"] = int(sum(p.numel() for p in model.parameters()))
    state_dict = on_cpu(model.state_dict())  # a model trained on a GPU is read by the CPU-only executive
    state = {"format": WEIGHTS_FORMAT, "classes": list(metadata["classes"]), "state_dict": state_dict}
    torch.save(state, path)
    path.with_suffix(".json").write_text(json.dumps(metadata, indent=2) + "\n")


def load_network(path: Path) -> tuple[DetectorNet, dict]:
    """Rebuild the network of a weights file (unpruned or pruned) and read its metadata."""
    path = Path(path)
    meta_path = path.with_suffix(".json")
    if not path.is_file():
        raise PerceptionError(PerceptionReason.MISSING_WEIGHTS, f"detector weights {path} not found; train them with `executive train-detector` or pass an existing file")
    if not meta_path.is_file():
        raise PerceptionError(PerceptionReason.MISSING_WEIGHTS, f"detector metadata {meta_path} not found next to {path.name}; it is written together with the weights")
    try:
        metadata = json.loads(meta_path.read_text())
        state = torch.load(path, map_location="cpu", weights_only=True)
    except (OSError, ValueError, RuntimeError, EOFError, pickle.UnpicklingError) as exc:
        raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"detector weights {path} could not be read ({type(exc).__name__}); re-create the file") from exc
    if not isinstance(state, dict) or state.get("format") != WEIGHTS_FORMAT or metadata.get("format") != WEIGHTS_FORMAT:
        raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"{path} is not a {WEIGHTS_FORMAT} detector file; re-create it with `executive train-detector`")
    missing = [key for key in ("classes", "input_size") if key not in metadata]
    if missing:
        raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"{meta_path} lacks {', '.join(missing)}; it is written together with the weights")
    if list(state["classes"]) != list(metadata["classes"]):
        raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"{path} and {meta_path.name} list different classes; they do not belong together")
    channels = tuple(metadata.get("input_channels", RGB_CHANNELS))
    if channels not in (RGB_CHANNELS, RGB_CHANNELS + (HEIGHT_CHANNEL,)):
        raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"{meta_path} lists input channels {list(channels)}; the detector "
                                                            f"reads {list(RGB_CHANNELS)}, optionally with {HEIGHT_CHANNEL!r}")
    arch = metadata.get("architecture", {})
    config = DetectorConfig(
        widths=tuple(arch.get("widths", DetectorConfig.widths)),
        head_width=int(arch.get("head_width", DetectorConfig.head_width)),
        input_size=tuple(metadata["input_size"]),
        num_classes=len(state["classes"]),
        channels=channels,
    )
    model = DetectorNet(config)
    conform_to_state_dict(model, state["state_dict"])
    try:
        model.load_state_dict(state["state_dict"])
    except RuntimeError as exc:
        raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"detector weights {path} do not match the detector network ({str(exc).splitlines()[0]})") from exc
    model.eval()
    return model, metadata


# ---------------------------------------------------------------- the detector


class Detector:
    """A trained category detector: ``detect(frame)`` -> detections in camera pixels; ``find(frame, category)``
    -> the target of a category instruction."""

    def __init__(
        self,
        model: DetectorNet,
        classes: tuple[str, ...],
        input_size: tuple[int, int],
        conf_threshold: float = 0.25,
        iou_threshold: float = 0.5,
        search_threshold: float = SEARCH_THRESHOLD,
        metadata: dict | None = None,
    ):
        self.model = fold_batchnorm(model)
        self.classes = tuple(classes)
        self.input_size = (int(input_size[0]), int(input_size[1]))
        self.conf_threshold = float(conf_threshold)
        self.iou_threshold = float(iou_threshold)
        self.search_threshold = float(search_threshold)
        self.metadata = metadata or {}
        self.channels = tuple(self.metadata.get("input_channels", RGB_CHANNELS))

    @classmethod
    def load(cls, path: str | Path | None = None) -> "Detector":
        """Load weights (None: the shipped pruned detector perception/weights/detector.pt) and their .json metadata."""
        path = Path(path) if path is not None else DEFAULT_WEIGHTS
        model, metadata = load_network(path)
        unknown = [c for c in metadata["classes"] if c not in CATEGORIES]
        if unknown:
            raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"{path.with_suffix('.json')} names classes {unknown} that are not detector categories")
        return cls(
            model,
            tuple(metadata["classes"]),
            tuple(metadata["input_size"]),
            conf_threshold=metadata.get("conf_threshold", 0.25),
            iou_threshold=metadata.get("iou_threshold", 0.5),
            search_threshold=metadata.get("search_threshold", SEARCH_THRESHOLD),
            metadata=metadata,
        )

    @torch.no_grad()
    def _cells(self, frame: RGBDFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """Every cell's box (A, 4) in letterbox pixels, its class probabilities (A, C), its centre (A, 2) in
        letterbox pixels, the letterbox scale."""
        boxed, scale = model_input(frame, self.input_size, self.channels)
        boxes, logits, points = flatten_outputs(self.model(to_tensor(boxed[None])))
        return boxes[0].numpy(), torch.sigmoid(logits[0]).numpy(), points.numpy(), scale

    @staticmethod
    def _in_image(boxes: np.ndarray, scale: float, image: np.ndarray) -> np.ndarray:
        h, w = image.shape[:2]
        boxes = boxes / scale
        boxes[:, [0, 2]] = np.clip(boxes[:, [0, 2]], 0, w)
        boxes[:, [1, 3]] = np.clip(boxes[:, [1, 3]], 0, h)
        return boxes

    def detect(self, frame: RGBDFrame) -> list[Detection]:
        """Objects of the known categories in the frame, highest confidence first."""
        cell_boxes, probabilities, _, scale = self._cells(frame)
        boxes, scores, class_ids = decode(cell_boxes, probabilities, self.conf_threshold, self.iou_threshold)
        return self._detections(self._in_image(boxes, scale, frame.rgb), scores, class_ids)

    def _detections(self, boxes: np.ndarray, scores: np.ndarray, class_ids: np.ndarray) -> list[Detection]:
        return [
            Detection(tuple(float(x) for x in box), self.classes[int(c)], float(s))
            for box, s, c in zip(boxes, scores, class_ids)
        ]

    def find(self, frame: RGBDFrame, category: str) -> Detection:
        """The object a category instruction names: its highest-confidence detection (``find_category``),
        with the cells' votes for the category.

        When no cell is confident of it, the user's word that it is in view still counts: the best box of
        that category alone, if its score reaches ``search_threshold``. A target lying on another object
        (a horse on a box) often scores below the detection threshold, or below the object it lies on.
        """
        rgb = frame.rgb
        cell_boxes, probabilities, points, scale = self._cells(frame)
        boxes, scores, class_ids = decode(cell_boxes, probabilities, self.conf_threshold, self.iou_threshold)
        try:
            found = find_category(self._detections(self._in_image(boxes, scale, rgb), scores, class_ids), category)
        except PerceptionError as exc:
            name = category.strip().lower()
            if exc.reason != PerceptionReason.TARGET_NOT_FOUND or name not in self.classes:
                raise
            boxes, scores, _ = decode(cell_boxes, probabilities[:, [self.classes.index(name)]], self.search_threshold,
                                      self.iou_threshold)
            if not len(scores):
                raise
            found = Detection(tuple(float(x) for x in self._in_image(boxes[:1], scale, rgb)[0]), name, float(scores[0]))
        column = self.classes.index(found.category)
        named = probabilities[:, column]
        # A cell's probabilities rise towards its object's box centre whatever lies there: a tape's
        # centre shows the box it lies on. Its share against the likeliest other class says which class the
        # pixels under it are (the box: near 0 at its own cells), where the probability alone does not.
        rival = np.delete(probabilities, column, axis=1).max(axis=1, initial=0.0)
        votes = np.column_stack((points / scale, named / (named + rival + VOTE_FLOOR)))
        return Detection(found.box, found.category, found.confidence, votes)


def _rgb_of(frame: RGBDFrame) -> np.ndarray:
    rgb = np.asarray(frame.rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise PerceptionError(PerceptionReason.BAD_FRAME, f"detector input must be an HxWx3 uint8 RGB image, got {rgb.dtype} array of shape {rgb.shape}")
    return rgb


def check_category(category: str) -> str:
    """The category's name as the detector spells it; ``unknown_category`` for a word it does not know."""
    name = category.strip().lower()
    if name not in CATEGORIES:
        raise PerceptionError(PerceptionReason.UNKNOWN_CATEGORY, f"unknown category {category!r}; known categories: {', '.join(CATEGORIES)}")
    return name


def find_category(detections: list[Detection], category: str) -> Detection:
    """The highest-confidence detection of ``category`` (the paper's box prompt for category mode)."""
    name = check_category(category)
    matches = [d for d in detections if d.category == name]
    if not matches:
        seen = sorted({d.category for d in detections})
        raise PerceptionError(PerceptionReason.TARGET_NOT_FOUND, f"no {name} detected in the image (detected: {', '.join(seen) if seen else 'nothing'})")
    return max(matches, key=lambda d: d.confidence)

"""Training and evaluation of the category detector (``perception.detector``), on the CPU unless
``TrainConfig.device`` names a GPU.

- Data: a folder written by ``perception.training.detector_data`` (``dataset.json`` +
  PNG images, boxes in image pixels, train/val/test splits).
- Assignment: YOLOv8's task-aligned assigner. For each ground-truth box, the
  cells whose centre lies inside it are ranked by score^0.5 * IoU^6 and the
  top 10 become positives; a cell claimed by two boxes goes to the one it
  overlaps most. The classification target is the alignment normalised per
  box to that box's best IoU (so the score learns to predict box quality).
- Loss: BCE over all cells and classes + GIoU on the positives, both weighted
  by the targets and normalised by their sum.
- Augmentation: horizontal and vertical flips (the camera looks straight
  down, so both are plausible views), HSV jitter, small random scale and shift.
  A height channel (``perception.detector.HEIGHT_CHANNEL``) moves with the
  image and keeps its values: colour jitter is for the colours.
- A network trained on RGB gains the height channel (``add_height_channel``)
  with zero weights on it, so it starts as the RGB network it was.
- Optimiser: AdamW, linear warm-up then cosine decay, an exponential moving
  average of the weights (what is evaluated and saved).
- Checkpoints after every epoch (resume continues at the next epoch); one JSON
  line per epoch in the log.
- Evaluation: mAP50 and mAP50-95 per class, written here (all-point
  interpolated AP, greedy matching by confidence, COCO's ten IoU thresholds).
"""
from __future__ import annotations

import copy
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import cv2
import numpy as np
import torch
from torch import nn

from perception.detector import (
    CATEGORIES,
    HEIGHT_CHANNEL,
    PAD_VALUE,
    RGB_CHANNELS,
    SEARCH_THRESHOLD,
    DetectorConfig,
    DetectorNet,
    box_iou,
    decode,
    flatten_outputs,
    letterbox,
    load_network,
    save_weights,
    to_tensor,
)
from perception.training.detector_data import DATA_FORMAT
from perception.training.devices import on_cpu
from perception.errors import PerceptionError, PerceptionReason

IOU_THRESHOLDS = np.round(np.arange(0.5, 0.96, 0.05), 2)
HUE_TURN_P = 0.5  # share of training images whose hue is turned anywhere on the wheel
GREY_P = 0.1  # share shown without colour


# ---------------------------------------------------------------- data


@dataclass
class DetectionData:
    """Images letterboxed to the network input, boxes (N, 4) in input pixels, labels (N,), split indices."""

    images: list[np.ndarray]
    boxes: list[np.ndarray]
    labels: list[np.ndarray]
    splits: dict[str, list[int]]
    classes: tuple[str, ...]
    input_size: tuple[int, int]
    info: dict = field(default_factory=dict)

    def subset(self, split: str) -> list[int]:
        return list(self.splits.get(split, []))


def load_dataset(folder: str | Path, input_size: tuple[int, int], channels: tuple[str, ...] = RGB_CHANNELS) -> DetectionData:
    """Read a detector data folder and letterbox every image (with its height channel when ``channels`` holds
    it) into ``input_size`` once."""
    folder = Path(folder)
    index = folder / "dataset.json"
    if not index.is_file():
        raise PerceptionError(PerceptionReason.MISSING_DATA, f"{index} not found; render the data set with `executive train-detector --generate N --data {folder}`")
    info = json.loads(index.read_text())
    if info.get("format") != DATA_FORMAT:
        raise PerceptionError(PerceptionReason.BAD_DATA, f"{index} is not a {DATA_FORMAT} index; re-render the data set")
    classes = tuple(info["classes"])
    if classes != CATEGORIES:
        raise PerceptionError(PerceptionReason.BAD_DATA, f"{index} lists classes {classes}, the detector expects {CATEGORIES}")
    images, boxes, labels = [], [], []
    for entry in info["images"]:
        path = folder / entry["file"]
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise PerceptionError(PerceptionReason.BAD_DATA, f"image {path} listed in {index} could not be read")
        boxed, scale = letterbox(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), input_size)
        if HEIGHT_CHANNEL in channels:
            boxed = np.dstack((boxed, _letterboxed_height(folder, entry, index, input_size)))
        images.append(boxed)
        boxes.append(np.asarray(entry["boxes"], dtype=np.float32).reshape(-1, 4) * scale)
        labels.append(np.asarray(entry["labels"], dtype=np.int64).reshape(-1))
    splits = {name: list(ids) for name, ids in info["splits"].items()}
    summary = {k: v for k, v in info.items() if k not in ("images", "splits")}
    return DetectionData(images, boxes, labels, splits, classes, tuple(input_size), summary)


def _letterboxed_height(folder: Path, entry: dict, index: Path, input_size: tuple[int, int]) -> np.ndarray:
    if "height_file" not in entry:
        raise PerceptionError(PerceptionReason.BAD_DATA, f"{index} has no height channel; render the data set with "
                                                         f"`executive train-detector --generate N --height --data {folder}`")
    height = cv2.imread(str(folder / entry["height_file"]), cv2.IMREAD_GRAYSCALE)
    if height is None:
        raise PerceptionError(PerceptionReason.BAD_DATA, f"height image {folder / entry['height_file']} listed in {index} could not be read")
    # Nearest, as the executive samples its depth: an edge's height is one surface's, never an average.
    return letterbox(height, input_size, pad=0, interpolation=cv2.INTER_NEAREST)[0]


def combine_datasets(sets: list[DetectionData]) -> DetectionData:
    """One data set of several (same classes and input size): images appended in order, each keeps its split."""
    if len(sets) == 1:
        return sets[0]
    first = sets[0]
    images, boxes, labels = [], [], []
    splits: dict[str, list[int]] = {}
    for data in sets:
        if data.classes != first.classes or data.input_size != first.input_size:
            raise PerceptionError(PerceptionReason.BAD_DATA, "data sets with different classes or input sizes cannot be combined")
        offset = len(images)
        images += data.images
        boxes += data.boxes
        labels += data.labels
        for name, ids in data.splits.items():
            splits.setdefault(name, []).extend(offset + i for i in ids)
    return DetectionData(images, boxes, labels, splits, first.classes, first.input_size, {"sets": [d.info for d in sets]})


def data_commands(data: DetectionData) -> list[str]:
    """The commands that rendered the data set(s), in order."""
    infos = data.info.get("sets", [data.info])
    return [info["command"] for info in infos if info.get("command")]


def augment(image: np.ndarray, boxes: np.ndarray, labels: np.ndarray, rng: np.random.Generator):
    """Random flips, HSV jitter and a small scale/shift; boxes follow, boxes pushed mostly out of view are dropped."""
    h, w = image.shape[:2]
    boxes = boxes.copy()
    if rng.random() < 0.5:
        image = image[:, ::-1]
        boxes[:, [0, 2]] = w - boxes[:, [2, 0]]
    if rng.random() < 0.5:
        image = image[::-1]
        boxes[:, [1, 3]] = h - boxes[:, [3, 1]]
    image = np.ascontiguousarray(image)

    scale = rng.uniform(0.85, 1.15)
    shift = rng.uniform(-0.08, 0.08, 2) * (w, h)
    centre = np.array([w / 2, h / 2])
    offset = centre - scale * centre + shift
    matrix = np.array([[scale, 0, offset[0]], [0, scale, offset[1]]], dtype=np.float32)
    border = (PAD_VALUE,) * 3 + (0,) * (image.shape[2] - 3)  # the height channel's padding is table level
    image = cv2.warpAffine(image, matrix, (w, h), flags=cv2.INTER_LINEAR, borderValue=border)
    moved = boxes * scale + np.tile(offset, 2)
    clipped = moved.copy()
    clipped[:, [0, 2]] = clipped[:, [0, 2]].clip(0, w)
    clipped[:, [1, 3]] = clipped[:, [1, 3]].clip(0, h)
    area = np.prod(moved[:, 2:] - moved[:, :2], axis=1)
    kept_area = np.prod(np.clip(clipped[:, 2:] - clipped[:, :2], 0, None), axis=1)
    keep = (kept_area > 0.4 * np.maximum(area, 1e-6)) & np.all(clipped[:, 2:] - clipped[:, :2] > 2, axis=1)

    image[:, :, :3] = recolour(np.ascontiguousarray(image[:, :, :3]), rng)  # a height channel keeps its values
    return image, clipped[keep].astype(np.float32), labels[keep]


def recolour(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """YOLO's HSV jitter, and on half the images a hue turned anywhere on the wheel or (rarely) no colour at all.

    A category must not be told by its colour: a real banana is green or spotted, a box any colour
    (texture-biased CNNs, Geirhos et al. 2019). Turning the hue of the whole image keeps every shape and
    shading and leaves the grey table grey.
    """
    gains = rng.uniform(-1, 1, 3) * (0.015, 0.5, 0.3) + 1  # hue, saturation, value (YOLO's defaults)
    hue_turn = rng.uniform(0, 180) if rng.random() < HUE_TURN_P else 0.0
    hue, sat, val = cv2.split(cv2.cvtColor(image, cv2.COLOR_RGB2HSV))
    x = np.arange(256, dtype=np.float32)
    lut_hue = ((x * gains[0] + hue_turn) % 180).astype(np.uint8)
    lut_sat = np.clip(x * gains[1], 0, 255).astype(np.uint8)
    lut_val = np.clip(x * gains[2], 0, 255).astype(np.uint8)
    hsv = cv2.merge((cv2.LUT(hue, lut_hue), cv2.LUT(sat, lut_sat), cv2.LUT(val, lut_val)))
    image = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    if rng.random() < GREY_P:
        image = np.repeat(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)[:, :, None], 3, axis=2)
    return image


def collate(samples):
    """(image, boxes, labels) samples -> images (B, C, H, W), boxes (B, M, 4), labels (B, M), valid mask (B, M)."""
    m = max(1, max(len(b) for _, b, _ in samples))
    boxes = torch.zeros(len(samples), m, 4)
    labels = torch.zeros(len(samples), m, dtype=torch.long)
    valid = torch.zeros(len(samples), m, dtype=torch.bool)
    for i, (_, b, lab) in enumerate(samples):
        boxes[i, : len(b)] = torch.from_numpy(b)
        labels[i, : len(b)] = torch.from_numpy(lab)
        valid[i, : len(b)] = True
    return to_tensor(np.stack([img for img, _, _ in samples])), boxes, labels, valid


# ---------------------------------------------------------------- assignment and loss


def pairwise_iou_torch(a: torch.Tensor, b: torch.Tensor, generalized: bool = False) -> torch.Tensor:
    """Elementwise (broadcast) IoU or GIoU of xyxy boxes."""
    lt = torch.maximum(a[..., :2], b[..., :2])
    rb = torch.minimum(a[..., 2:], b[..., 2:])
    inter = (rb - lt).clamp(min=0).prod(-1)
    area_a = (a[..., 2:] - a[..., :2]).clamp(min=0).prod(-1)
    area_b = (b[..., 2:] - b[..., :2]).clamp(min=0).prod(-1)
    union = area_a + area_b - inter + 1e-7
    iou = inter / union
    if not generalized:
        return iou
    hull = (torch.maximum(a[..., 2:], b[..., 2:]) - torch.minimum(a[..., :2], b[..., :2])).clamp(min=0).prod(-1) + 1e-7
    return iou - (hull - union) / hull


@torch.no_grad()
def task_aligned_assign(scores, pred_boxes, points, gt_boxes, gt_labels, gt_valid, topk=10, alpha=0.5, beta=6.0):
    """YOLOv8's task-aligned assignment.

    scores (B, A, C) probabilities, pred_boxes (B, A, 4), points (A, 2), gt_* (B, M, ...).
    Returns target boxes (B, A, 4), target scores (B, A, C), foreground mask (B, A).
    """
    b, a, c = scores.shape
    inside = torch.cat((points[None, None] - gt_boxes[:, :, None, :2], gt_boxes[:, :, None, 2:] - points[None, None]), -1).amin(-1) > 1e-9
    inside &= gt_valid[:, :, None]
    iou = pairwise_iou_torch(gt_boxes[:, :, None, :], pred_boxes[:, None, :, :]).clamp(min=0)
    class_score = torch.gather(scores.transpose(1, 2), 1, gt_labels[:, :, None].expand(-1, -1, a))
    align = class_score.pow(alpha) * iou.pow(beta) * inside
    top = align.topk(min(topk, a), dim=-1).indices
    positive = torch.zeros_like(align).scatter_(-1, top, 1.0) * inside

    claimed = positive.sum(1)
    if (claimed > 1).any():
        best_gt = nn.functional.one_hot(iou.argmax(1), gt_boxes.shape[1]).transpose(1, 2).float()
        positive = torch.where((claimed > 1)[:, None, :], best_gt, positive)
    foreground = positive.sum(1) > 0
    gt_index = positive.argmax(1)
    target_boxes = torch.gather(gt_boxes, 1, gt_index[..., None].expand(-1, -1, 4))
    target_labels = torch.gather(gt_labels, 1, gt_index)

    align = align * positive
    best_align = align.amax(-1, keepdim=True)
    best_iou = (iou * positive).amax(-1, keepdim=True)
    quality = (align * best_iou / (best_align + 1e-9)).amax(1) * foreground
    target_scores = nn.functional.one_hot(target_labels, c).float() * quality[..., None]
    return target_boxes, target_scores, foreground


class DetectionLoss:
    """BCE classification + GIoU box loss with task-aligned targets (YOLOv8's gains 0.5 and 7.5)."""

    cls_gain = 0.5
    box_gain = 7.5

    def __call__(self, outputs, gt_boxes, gt_labels, gt_valid) -> tuple[torch.Tensor, dict[str, float]]:
        boxes, logits, points = flatten_outputs(outputs)
        target_boxes, target_scores, foreground = task_aligned_assign(
            torch.sigmoid(logits.detach()), boxes.detach(), points, gt_boxes, gt_labels, gt_valid
        )
        norm = target_scores.sum().clamp(min=1.0)
        cls_loss = nn.functional.binary_cross_entropy_with_logits(logits, target_scores, reduction="sum") / norm
        if foreground.any():
            weight = target_scores.sum(-1)[foreground]
            giou = pairwise_iou_torch(boxes[foreground], target_boxes[foreground], generalized=True)
            box_loss = ((1.0 - giou) * weight).sum() / norm
        else:
            box_loss = boxes.sum() * 0.0
        loss = self.cls_gain * cls_loss + self.box_gain * box_loss
        return loss, {"cls": float(cls_loss.detach()), "box": float(box_loss.detach())}


# ---------------------------------------------------------------- evaluation


def match_detections(pred_boxes, pred_scores, pred_classes, gt_boxes, gt_classes, thresholds=IOU_THRESHOLDS) -> np.ndarray:
    """True positives (N, T) of one image: per threshold, detections in order of confidence take the
    best-overlapping still-unmatched ground truth of their class with IoU >= the threshold."""
    tp = np.zeros((len(pred_boxes), len(thresholds)), dtype=bool)
    if len(pred_boxes) == 0 or len(gt_boxes) == 0:
        return tp
    iou = box_iou(pred_boxes, gt_boxes)
    iou[np.asarray(pred_classes)[:, None] != np.asarray(gt_classes)[None, :]] = 0.0
    order = np.argsort(-np.asarray(pred_scores), kind="stable")
    for t, threshold in enumerate(thresholds):
        taken = np.zeros(len(gt_boxes), dtype=bool)
        for i in order:
            candidates = np.where(~taken & (iou[i] >= threshold - 1e-9), iou[i], -1.0)
            j = int(np.argmax(candidates))
            if candidates[j] >= 0:
                taken[j] = True
                tp[i, t] = True
    return tp


def average_precision(tp: np.ndarray, scores: np.ndarray, num_gt: int) -> np.ndarray:
    """All-point interpolated AP per IoU threshold from true-positive flags (N, T) of one class."""
    if num_gt == 0:
        return np.full(tp.shape[1], np.nan)
    if len(tp) == 0:
        return np.zeros(tp.shape[1])
    order = np.argsort(-scores, kind="stable")
    tp = tp[order].astype(np.float64)
    tp_cum = np.cumsum(tp, 0)
    fp_cum = np.cumsum(1.0 - tp, 0)
    recall = tp_cum / num_gt
    precision = tp_cum / (tp_cum + fp_cum)
    ap = np.zeros(tp.shape[1])
    for t in range(tp.shape[1]):
        mrec = np.concatenate(([0.0], recall[:, t], [1.0]))
        mpre = np.concatenate(([1.0], precision[:, t], [0.0]))
        mpre = np.flip(np.maximum.accumulate(np.flip(mpre)))
        steps = np.nonzero(mrec[1:] != mrec[:-1])[0]
        ap[t] = np.sum((mrec[steps + 1] - mrec[steps]) * mpre[steps + 1])
    return ap


def mean_average_precision(predictions, ground_truth, classes) -> dict:
    """predictions / ground_truth: per image (boxes, scores, class ids) / (boxes, class ids).

    Returns {"mAP50", "mAP50-95", "per_class": {name: {"AP50", "AP50-95", "instances"}}}; classes
    without instances are left out of the means.
    """
    tps, scores, pred_classes = [], [], []
    gt_counts = np.zeros(len(classes), dtype=np.int64)
    for (boxes, s, c), (gt_boxes, gt_classes) in zip(predictions, ground_truth):
        tps.append(match_detections(boxes, s, c, gt_boxes, gt_classes))
        scores.append(np.asarray(s, dtype=np.float64))
        pred_classes.append(np.asarray(c, dtype=np.int64))
        gt_counts += np.bincount(np.asarray(gt_classes, dtype=np.int64), minlength=len(classes))
    tp = np.concatenate(tps) if tps else np.zeros((0, len(IOU_THRESHOLDS)), bool)
    scores = np.concatenate(scores) if scores else np.zeros(0)
    pred_classes = np.concatenate(pred_classes) if pred_classes else np.zeros(0, np.int64)
    per_class = {}
    aps = []
    for k, name in enumerate(classes):
        ap = average_precision(tp[pred_classes == k], scores[pred_classes == k], int(gt_counts[k]))
        per_class[name] = {"AP50": float(ap[0]), "AP50-95": float(np.mean(ap)), "instances": int(gt_counts[k])}
        if gt_counts[k]:
            aps.append(ap)
    aps = np.array(aps) if aps else np.zeros((1, len(IOU_THRESHOLDS)))
    return {"mAP50": float(aps[:, 0].mean()), "mAP50-95": float(aps.mean()), "per_class": per_class}


@torch.no_grad()
def evaluate(model: nn.Module, data: DetectionData, split: str, batch_size: int = 16,
             conf_threshold: float = 0.001, iou_threshold: float = 0.6) -> dict:
    """mAP of ``model`` on one split (boxes compared in network-input pixels), on the device the model is on."""
    was_training = model.training
    model.eval()
    device = next(model.parameters()).device
    predictions, ground_truth = [], []
    ids = data.subset(split)
    for start in range(0, len(ids), batch_size):
        chunk = ids[start : start + batch_size]
        boxes, logits, _ = flatten_outputs(model(to_tensor(np.stack([data.images[i] for i in chunk])).to(device)))
        for img_boxes, img_probs, i in zip(boxes.cpu().numpy(), torch.sigmoid(logits).cpu().numpy(), chunk):
            predictions.append(decode(img_boxes, img_probs, conf_threshold, iou_threshold, max_detections=300))
            ground_truth.append((data.boxes[i], data.labels[i]))
    model.train(was_training)
    result = mean_average_precision(predictions, ground_truth, data.classes)
    result["images"] = len(ids)
    return result


# ---------------------------------------------------------------- training


class ModelEMA:
    """Exponential moving average of the weights, with YOLO's warm-up of the decay."""

    def __init__(self, model: nn.Module, decay: float = 0.999, tau: float = 500.0, updates: int = 0):
        self.model = copy.deepcopy(model).eval()
        for p in self.model.parameters():
            p.requires_grad_(False)
        self.decay, self.tau, self.updates = decay, tau, updates

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        self.updates += 1
        d = self.decay * (1 - math.exp(-self.updates / self.tau))
        current = model.state_dict()
        for name, value in self.model.state_dict().items():
            if value.dtype.is_floating_point:
                value.mul_(d).add_(current[name].detach(), alpha=1 - d)
            else:
                value.copy_(current[name])


@dataclass
class TrainConfig:
    epochs: int = 40
    batch_size: int = 16
    lr: float = 2e-3
    weight_decay: float = 5e-4
    warmup_epochs: float = 1.0
    seed: int = 0
    threads: int = 1
    device: str = "cpu"  # torch device of the model, its EMA and the batches; weights and checkpoints are written as CPU tensors


def train(
    model: nn.Module,
    data: DetectionData,
    config: TrainConfig,
    checkpoint: Path | None = None,
    resume: bool = False,
    log: Callable[[str], None] = print,
    log_file: Path | None = None,
    eval_split: str = "val",
) -> tuple[nn.Module, list[dict]]:
    """Train ``model`` in place for ``config.epochs``; returns (EMA model, per-epoch history), both models on
    ``config.device``.

    With ``checkpoint``, the state is saved after every epoch; ``resume`` continues
    from it (same model shapes required, on any device).
    """
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    model.to(config.device)
    for p in model.parameters():  # a model that came out of an EMA (pruning's fine-tuning) is frozen
        p.requires_grad_(True)
    train_ids = data.subset("train")
    if not train_ids:
        raise PerceptionError(PerceptionReason.BAD_DATA, "the data set has no training images")
    steps_per_epoch = math.ceil(len(train_ids) / config.batch_size)
    total_steps = steps_per_epoch * config.epochs
    warmup_steps = max(1, int(config.warmup_epochs * steps_per_epoch))

    decay, no_decay = [], []
    for name, p in model.named_parameters():
        (no_decay if p.ndim <= 1 else decay).append(p)
    optimizer = torch.optim.AdamW(
        [{"params": decay, "weight_decay": config.weight_decay}, {"params": no_decay, "weight_decay": 0.0}], lr=config.lr
    )
    ema = ModelEMA(model)
    history: list[dict] = []
    start_epoch = 0
    if resume and checkpoint is not None and Path(checkpoint).is_file():
        state = torch.load(checkpoint, map_location="cpu", weights_only=False)
        model.load_state_dict(state["model"])
        ema.model.load_state_dict(state["ema"])
        ema.updates = state["ema_updates"]
        optimizer.load_state_dict(state["optimizer"])
        history = state["history"]
        start_epoch = state["epoch"] + 1
        log(f"resumed from {checkpoint} after epoch {start_epoch}")

    loss_fn = DetectionLoss()
    step = start_epoch * steps_per_epoch
    for epoch in range(start_epoch, config.epochs):
        rng = np.random.default_rng(config.seed * 100003 + epoch)
        order = rng.permutation(train_ids)
        model.train()
        t0 = time.time()
        sums = {"loss": 0.0, "cls": 0.0, "box": 0.0}
        for batch_start in range(0, len(order), config.batch_size):
            chunk = order[batch_start : batch_start + config.batch_size]
            batch = collate([augment(data.images[i], data.boxes[i], data.labels[i], rng) for i in chunk])
            images, boxes, labels, valid = (t.to(config.device) for t in batch)
            lr = config.lr * (step + 1) / warmup_steps if step < warmup_steps else 0.5 * config.lr * (
                1 + math.cos(math.pi * (step - warmup_steps) / max(1, total_steps - warmup_steps))
            ) + 0.01 * config.lr
            for group in optimizer.param_groups:
                group["lr"] = lr
            loss, parts = loss_fn(model(images), boxes, labels, valid)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            optimizer.step()
            ema.update(model)
            step += 1
            sums["loss"] += float(loss.detach()) * len(chunk)
            sums["cls"] += parts["cls"] * len(chunk)
            sums["box"] += parts["box"] * len(chunk)
        train_s = time.time() - t0
        metrics = evaluate(ema.model, data, eval_split) if data.subset(eval_split) else {"mAP50": float("nan"), "mAP50-95": float("nan")}
        record = {
            "epoch": epoch + 1,
            "epochs": config.epochs,
            **{k: v / len(order) for k, v in sums.items()},
            "lr": lr,
            f"{eval_split}_mAP50": metrics["mAP50"],
            f"{eval_split}_mAP50-95": metrics["mAP50-95"],
            "train_s": round(train_s, 1),
            "time": time.strftime("%H:%M:%S"),
        }
        history.append(record)
        log(
            f"epoch {epoch + 1}/{config.epochs} loss {record['loss']:.3f} (cls {record['cls']:.3f}, box {record['box']:.3f}) "
            f"{eval_split} mAP50 {metrics['mAP50']:.3f} mAP50-95 {metrics['mAP50-95']:.3f} [{train_s:.0f} s]"
        )
        if log_file is not None:
            with open(log_file, "a") as fh:
                fh.write(json.dumps(record) + "\n")
        if checkpoint is not None:
            Path(checkpoint).parent.mkdir(parents=True, exist_ok=True)
            torch.save(
                on_cpu({"model": model.state_dict(), "ema": ema.model.state_dict(), "ema_updates": ema.updates,
                        "optimizer": optimizer.state_dict(), "epoch": epoch, "history": history}),
                checkpoint,
            )
    return ema.model, history


def metadata_for(model: nn.Module, data: DetectionData, config: DetectorConfig, extra: dict) -> dict:
    """The .json written next to detector weights: architecture, classes, input, data parameters, + extra."""
    return {
        "classes": list(data.classes),
        "input_size": list(data.input_size),
        "input_channels": list(config.channels),
        "architecture": {
            "type": "YOLOv8-style anchor-free, decoupled head, strides 8/16/32 (perception.detector.DetectorNet)",
            "widths": list(config.widths),
            "head_width": config.head_width,
        },
        "conf_threshold": 0.25,
        "search_threshold": SEARCH_THRESHOLD,
        "iou_threshold": 0.5,
        "data": data.info,
        **extra,
    }


def load_for_training(path: Path) -> tuple[nn.Module, dict]:
    """A saved detector (unpruned or pruned) ready to fine-tune."""
    model, metadata = load_network(path)
    model.train()
    return model, metadata


def add_height_channel(model: DetectorNet) -> None:
    """Give an RGB network's first convolution a height input with zero weights: its outputs are unchanged
    until training teaches it what heights mean."""
    conv = model.stem.conv
    if conv.in_channels != len(RGB_CHANNELS):
        raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"the network already reads {conv.in_channels} input channels")
    widened = nn.Conv2d(conv.in_channels + 1, conv.out_channels, conv.kernel_size, conv.stride, conv.padding, bias=False)
    with torch.no_grad():
        widened.weight.zero_()
        widened.weight[:, : conv.in_channels] = conv.weight
    model.stem.conv = widened

"""Training the grasp network (GR-ConvNet style) on the rendered scenes of :mod:`perception.training.grasp_data`.

Targets are drawn from the label rectangles as GR-ConvNet does: inside the
middle third of every rectangle (along its axis, full jaw size across) the
quality is 1, the angle maps hold cos(2 theta) and sin(2 theta) and the width
map the opening divided by the width scale. The loss is the sum of the four
smooth-L1 losses. Augmentation rotates and flips the network input and the
rectangles together, so the angles stay consistent with the image.

Training is deterministic from a seed: every epoch draws its order,
augmentation and dropout from generators seeded by (seed, epoch), so a run
resumed from the checkpoint of epoch k continues exactly like an
uninterrupted one (bit for bit on the CPU; on a GPU up to the rounding of
its kernels, which is not fixed from run to run).
"""
from __future__ import annotations

import copy
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Callable

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from perception.correction import CorrectionParams, correct_grasp
from perception.errors import PerceptionError, PerceptionReason
from perception.training.devices import on_cpu
from perception.training.grasp_data import LabelledImage, LabelParams, list_images, read_camera, read_labelled_image
from perception.grasp_net import (INPUT_CHANNELS, GenerativeResnet, GraspNetwork, network_from_state_dict, read_checkpoint,
                                  save_state_dict, training_scale_of)
from perception.lift import pixels_for_distance
from perception.metric import grasp_matches
from perception.postprocess import PostprocessParams, net_targets, wrap_angle
from perception.preprocess import (NET_INPUT_SIZE, CropTransform, fill_depth_holes, normalise_depth, normalise_rgb,
                                   table_pixels_per_metre)
from perception.selection import select_grasps


def rotate_flip(x: np.ndarray, rects: np.ndarray, angle: float, flip: bool) -> tuple[np.ndarray, np.ndarray]:
    """Rotate a CxHxW input about its centre by ``angle`` (rad, from +u towards +v), then mirror u if ``flip``.

    rects: (N, 5) rows (u, v, angle, opening, jaw) in the same pixels; they are
    transformed so that they still describe the same grasps on the new image.
    """
    c, h, w = x.shape
    cu, cv_ = (w - 1) / 2.0, (h - 1) / 2.0
    ca, sa = math.cos(angle), math.sin(angle)
    M = np.array([[ca, -sa, cu - ca * cu + sa * cv_], [sa, ca, cv_ - sa * cu - ca * cv_]])
    if flip:
        M = np.array([[-1.0, 0.0, w - 1.0], [0.0, 1.0, 0.0]]) @ np.vstack([M, [0.0, 0.0, 1.0]])
    image = np.ascontiguousarray(x.transpose(1, 2, 0))
    out = cv2.warpAffine(image, M, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    if out.ndim == 2:
        out = out[:, :, None]
    out = out.transpose(2, 0, 1)
    r = np.array(rects, dtype=np.float64).reshape(-1, 5).copy()
    if len(r):
        uv1 = np.column_stack([r[:, 0], r[:, 1], np.ones(len(r))])
        r[:, :2] = uv1 @ M.T
        theta = r[:, 2] + angle
        if flip:
            theta = -theta
        r[:, 2] = wrap_angle(theta)
    return np.ascontiguousarray(out, dtype=x.dtype), r


def rect_corners(u: float, v: float, angle: float, length: float, jaw: float) -> np.ndarray:
    """4x2 corners (u, v) of a grasp rectangle: +-length/2 along the axis, +-jaw/2 across it."""
    d = np.array([math.cos(angle), math.sin(angle)])
    n = np.array([-d[1], d[0]])
    c = np.array([u, v])
    a, b = d * length / 2, n * jaw / 2
    return np.array([c - a - b, c + a - b, c + a + b, c - a + b])


def draw_targets(rects: np.ndarray, size: int = NET_INPUT_SIZE,
                 postprocess: PostprocessParams = PostprocessParams()) -> np.ndarray:
    """4xSxS float32 targets (quality, cos 2a, sin 2a, width label) from (N, 5) rectangles in net pixels.

    The angle and width encodings are :func:`perception.postprocess.net_targets`,
    the inverse of the post-processing the shipped network is read with.
    """
    q = np.zeros((size, size), np.float32)
    cos2 = np.zeros((size, size), np.float32)
    sin2 = np.zeros((size, size), np.float32)
    width = np.zeros((size, size), np.float32)
    rects = np.asarray(rects, dtype=np.float64).reshape(-1, 5)
    if len(rects):
        cos_t, sin_t, width_t = net_targets(rects[:, 2], rects[:, 3], postprocess)
        for (u, v, theta, opening, jaw), c, s_, w_ in zip(rects, cos_t, sin_t, width_t):
            poly = np.rint(rect_corners(u, v, theta, opening / 3.0, jaw)).astype(np.int32)
            cv2.fillPoly(q, [poly], 1.0)
            cv2.fillPoly(cos2, [poly], float(c))
            cv2.fillPoly(sin2, [poly], float(s_))
            cv2.fillPoly(width, [poly], float(w_))
    return np.stack([q, cos2, sin2, width])


# ---------------------------------------------------------------- samples

ROTATION_PATCH = 320  # >= 224 * sqrt(2): a rotated 224 crop of it never reaches the patch border


def image_rects(image: LabelledImage, objects=None) -> np.ndarray:
    """(N, 5) label rectangles (u, v, angle, opening, jaw) in camera pixels of the given objects (default all)."""
    chosen = image.objects if objects is None else objects
    rows = [(g.u, g.v, g.angle, g.opening_px, g.jaw_px) for o in chosen for g in o.grasps]
    return np.array(rows, dtype=np.float64).reshape(-1, 5)


def training_sample(image: LabelledImage, rng: np.random.Generator, augment: bool = True,
                    size: int = NET_INPUT_SIZE, window: int | None = None, pixels_per_metre: float | None = None,
                    scale_jitter: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """One (input 4xSxS, targets 4xSxS) pair: a crop around a random labelled object (or the image centre),
    randomly rotated and mirrored when ``augment``, normalised as :func:`perception.preprocess.preprocess` does.

    ``pixels_per_metre``: the image is resampled to show the table at this scale, as the executive resizes
    every frame to its weights' training scale (``GraspNetwork.default_crop``); None keeps the image's own.
    ``scale_jitter`` (with ``augment``): the scale is then multiplied by a factor drawn from
    [1 - j, 1 + j], so that the network holds when a camera's scale is not exactly the one it trained at.

    ``window``: return only a ``window`` x ``window`` part of the normalised
    crop (around a random label most of the time). The network is fully
    convolutional, so it trains on the same pixels and statistics as it sees
    at 224 px, at a fraction of the cost.
    """
    h, w = image.depth.shape
    zoom = 1.0 if pixels_per_metre is None else pixels_per_metre / table_pixels_per_metre(image.depth, image.K, image.T_base_camera)
    if augment and scale_jitter > 0:
        zoom *= float(rng.uniform(1.0 - scale_jitter, 1.0 + scale_jitter))
    labelled = [o for o in image.objects if o.grasps]
    if labelled and rng.random() > 0.25:
        vs, us = np.nonzero(image.object_mask(labelled[int(rng.integers(len(labelled)))].index))
        centre = np.array([us.mean(), vs.mean()]) + rng.uniform(-size / 3, size / 3, 2) / zoom
    else:
        centre = np.array([(w - 1) / 2.0, (h - 1) / 2.0])
    patch = min(ROTATION_PATCH if augment else size, h, w)
    # The camera pixels that show what ``patch`` net-scale pixels show; resampled to ``patch`` below.
    seen = patch if zoom == 1.0 else min(int(round(patch / zoom)), h, w)
    crop = CropTransform.around((float(centre[0]), float(centre[1])), (h, w), seen, seen)
    rows, cols = crop.camera_slices
    depth = fill_depth_holes(image.depth[rows, cols], source=f"{image.stem} depth")
    rgb = image.rgb[rows, cols]
    rects = image_rects(image)
    rects[:, 0] -= crop.u0
    rects[:, 1] -= crop.v0
    if seen != patch:
        depth = cv2.resize(depth, (patch, patch), interpolation=cv2.INTER_LINEAR)
        rgb = cv2.resize(np.ascontiguousarray(rgb), (patch, patch), interpolation=cv2.INTER_LINEAR)
        factor = patch / seen
        rects[:, :2] = (rects[:, :2] + 0.5) * factor - 0.5  # pixel centres, as CropTransform maps them
        rects[:, 3:] *= factor
    stack = np.empty((4, patch, patch), np.float32)
    stack[0] = depth
    stack[1:] = rgb.transpose(2, 0, 1)
    if augment:
        stack, rects = rotate_flip(stack, rects, float(rng.uniform(-math.pi, math.pi)), bool(rng.random() < 0.5))
    o = (patch - size) // 2
    stack = stack[:, o:o + size, o:o + size]
    rects[:, :2] -= o
    x = np.empty((INPUT_CHANNELS, size, size), np.float32)
    x[0] = normalise_depth(stack[0])
    x[1:] = normalise_rgb(np.clip(stack[1:], 0, 255).transpose(1, 2, 0))
    targets = draw_targets(rects, size)
    if window is None or window >= size:
        return x, targets
    on_labels = np.argwhere(targets[0] > 0.5)
    if len(on_labels) and rng.random() > 0.2:
        v, u = on_labels[int(rng.integers(len(on_labels)))] + rng.integers(-window // 5, window // 5 + 1, 2)
    else:
        v, u = rng.integers(0, size, 2)
    v0 = int(np.clip(v - window // 2, 0, size - window))
    u0 = int(np.clip(u - window // 2, 0, size - window))
    return (np.ascontiguousarray(x[:, v0:v0 + window, u0:u0 + window]),
            np.ascontiguousarray(targets[:, v0:v0 + window, u0:u0 + window]))


def grasp_loss(outputs, targets: torch.Tensor) -> tuple[torch.Tensor, dict[str, float]]:
    """GR-ConvNet's loss: the sum of smooth-L1 losses of the quality, cos, sin and width maps."""
    names = ("quality", "cos", "sin", "width")
    parts = {n: F.smooth_l1_loss(o, targets[:, i:i + 1]) for i, (n, o) in enumerate(zip(names, outputs))}
    total = sum(parts.values())
    return total, {n: float(v.detach()) for n, v in parts.items()}


# ---------------------------------------------------------------- evaluation


def frame_of(image: LabelledImage):
    from hardware.types import RGBDFrame

    return RGBDFrame(rgb=image.rgb, depth=image.depth, K=image.K, T_base_camera=image.T_base_camera, stamp=0.0)


def _inside_fraction(mask: np.ndarray, crop: CropTransform) -> float:
    rows, cols = crop.camera_slices
    total = int(mask.sum())
    return float(mask[rows, cols].sum()) / total if total else 0.0


def executive_correction(frame, grasp, mask: np.ndarray, base: CorrectionParams = CorrectionParams(),
                         max_opening: float = 0.12) -> CorrectionParams:
    """Algorithm 1's parameters as the executive's CorrectPose stage sets them: the width bound is the
    gripper's opening in pixels at the object, the margin is the default (given for 640 px wide images)."""
    try:
        max_width_px = pixels_for_distance(frame, grasp.center, max_opening, mask)
    except PerceptionError:
        max_width_px = base.max_width_px
    return replace(base, max_width_px=max_width_px, margin_px=base.margin_px * frame.width / 640)


def evaluate(network: GraspNetwork, images, held_out_only: bool = False, min_inside: float = 0.95,
             crop_mode: str = "default") -> dict:
    """Rectangle-metric accuracy of the best in-mask grasp per object, raw and after Algorithm 1.

    For every labelled object (only held-out ones when ``held_out_only``): the
    grasp is argmax(Q * M) (perception.selection), corrected with the
    executive's parameters, and it is correct when it matches one of that
    object's label rectangles (perception.metric). ``crop_mode`` "default":
    the network sees its default centred crop (what the executive's Perceive
    stage uses) and only objects at least ``min_inside`` inside it count;
    "object": a 224 px crop centred on each object, so every object counts.
    images: LabelledImage items or paths of their ``*_RGB.png`` files.
    """
    totals = {"images": 0, "objects": 0, "raw": 0, "corrected": 0, "corrected_label_margin": 0, "skipped_outside_crop": 0}
    per_category: dict[str, list[int]] = {}
    for item in images:
        image = item if isinstance(item, LabelledImage) else read_labelled_image(item)
        frame = frame_of(image)
        crop = network.default_crop(frame)
        maps = None
        counted = False
        for obj in image.objects:
            if not obj.grasps or (held_out_only and not obj.held_out):
                continue
            mask = image.object_mask(obj.index)
            if crop_mode == "object":
                vs, us = np.nonzero(mask)
                crop = CropTransform.around((float(us.mean()), float(vs.mean())), mask.shape)
                maps = None
            elif _inside_fraction(mask, crop) < min_inside:
                totals["skipped_outside_crop"] += 1
                continue
            if maps is None:
                maps = network.predict(frame, crop)
            truth = image_rects(image, [obj])
            try:
                raw = select_grasps(maps, mask, k=1)[0]
                raw_ok = grasp_matches(raw, truth)
                params = executive_correction(frame, raw, mask)
                corrected_ok = grasp_matches(correct_grasp(raw, mask, params).grasp, truth)
                # Algorithm 1's margin is set per annotation style (the paper: 25 px Cornell, 5 px Jacquard);
                # the labels here add LabelParams.margin on each side.
                label_margin = pixels_for_distance(frame, raw.center, 2 * LabelParams().margin, mask)
                matched = correct_grasp(raw, mask, replace(params, margin_px=label_margin)).grasp
                label_margin_ok = grasp_matches(matched, truth)
            except PerceptionError:
                raw_ok = corrected_ok = label_margin_ok = False
            totals["objects"] += 1
            totals["raw"] += int(raw_ok)
            totals["corrected"] += int(corrected_ok)
            totals["corrected_label_margin"] += int(label_margin_ok)
            c = per_category.setdefault(obj.category, [0, 0, 0])
            c[0] += 1
            c[1] += int(raw_ok)
            c[2] += int(corrected_ok)
            counted = True
        totals["images"] += int(counted)
    n = max(totals["objects"], 1)
    return {
        **totals,
        "raw_accuracy": totals["raw"] / n,
        "corrected_accuracy": totals["corrected"] / n,
        "corrected_label_margin_accuracy": totals["corrected_label_margin"] / n,
        "per_category": {k: {"objects": v[0], "raw": v[1] / v[0], "corrected": v[2] / v[0]}
                         for k, v in sorted(per_category.items())},
    }


# ---------------------------------------------------------------- training


@dataclass(frozen=True)
class TrainConfig:
    """The training schedule (sized for a 2-core CPU: channel size 8, about a thousand 224 px images)."""

    epochs: int = 12
    batch_size: int = 4  # small batches: more steps in the few epochs a shared CPU allows
    learning_rate: float = 1e-3
    final_lr_fraction: float = 0.1  # cosine decay to this share of the learning rate
    channel_size: int = 8
    dropout: float = 0.1
    seed: int = 0
    augment: bool = True
    window: int | None = 128  # train on this part of each 224 px input (see training_sample); None = all of it
    num_threads: int = 1  # on a shared 2-core machine one thread trains faster than two
    max_val_images: int | None = None
    device: str = "cpu"  # torch device of the model and batches; the weights are written as CPU tensors
    scale_jitter: float = 0.0  # pixel-scale augmentation: each sample's scale times a factor in [1 - j, 1 + j]
    init: str | None = None  # weights to start from (fine-tuning), which keeps the pixel scale they were trained at
    extra_data: tuple[str, ...] = ()  # more data folders whose train and val images join the data folder's


class Progress:
    """A one-line text progress bar on stderr (redrawn in place on a terminal, every 10% otherwise)."""

    def __init__(self, total: int, prefix: str, stream=sys.stderr):
        self.total, self.prefix, self.stream = max(total, 1), prefix, stream
        self.tty = hasattr(stream, "isatty") and stream.isatty()
        self.start = time.monotonic()
        self.last_decile = -1

    def update(self, done: int, status: str = "") -> None:
        frac = min(done / self.total, 1.0)
        decile = int(frac * 10)
        if not self.tty and decile == self.last_decile and done != self.total:
            return
        self.last_decile = decile
        bar = "#" * int(frac * 24) + "." * (24 - int(frac * 24))
        elapsed = time.monotonic() - self.start
        eta = elapsed / frac - elapsed if frac > 0 else 0.0
        line = f"{self.prefix} [{bar}] {done}/{self.total} {status} {elapsed:.0f}s eta {eta:.0f}s"
        self.stream.write(("\r" + line) if self.tty else (line + "\n"))
        if self.tty and done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def _learning_rate(config: TrainConfig, epoch: int) -> float:
    t = epoch / max(config.epochs - 1, 1)
    f = config.final_lr_fraction
    return config.learning_rate * (f + (1 - f) * 0.5 * (1 + math.cos(math.pi * t)))


def network_for_eval(model: GenerativeResnet, source: str, pixels_per_metre: float | None = None) -> GraspNetwork:
    """A GraspNetwork (folded, channels-last, the default post-processing, frames resized to the training
    scale ``pixels_per_metre``) around a CPU copy of ``model``: validation sees the network as the executive
    runs it."""
    return GraspNetwork(copy.deepcopy(model).cpu().eval(), source, pixels_per_metre=pixels_per_metre)


def _without_device(config: dict) -> dict:
    """A configuration without its device: a checkpoint made on a GPU resumes on the CPU and back."""
    return {k: v for k, v in config.items() if k != "device"}


def train(data_dir: str | Path, out: str | Path, config: TrainConfig = TrainConfig(), resume: bool = False,
          run_dir: str | Path | None = None, log: Callable[[str], None] = print, progress: bool = True,
          stop_after: int | None = None) -> dict:
    """Train on ``data_dir``/train, select by val accuracy, write the best weights to ``out``.

    Every epoch ends with a checkpoint (``run_dir``/checkpoint.pt, default
    ``data_dir``/runs) and a line in ``run_dir``/train.log; ``resume`` continues
    after the last finished epoch. ``stop_after`` ends this call after that
    many epochs in total (a planned interruption; resume later). Returns the
    history and the best epoch.
    """
    data_dir, out = Path(data_dir), Path(out)
    run_dir = Path(run_dir) if run_dir is not None else data_dir / "runs"
    run_dir.mkdir(parents=True, exist_ok=True)
    checkpoint_path = run_dir / "checkpoint.pt"
    log_path = run_dir / "train.log"
    train_files = training_images(data_dir, config, "train")
    val_files = training_images(data_dir, config, "val")[: config.max_val_images]
    scale = sample_scale(data_dir, config)
    torch.set_num_threads(config.num_threads)
    torch.manual_seed(config.seed)
    model = GenerativeResnet(INPUT_CHANNELS, config.channel_size, dropout_prob=config.dropout)
    if config.init is not None:
        start = network_from_state_dict(read_checkpoint(config.init), source=str(config.init))
        if start.channel_size != config.channel_size:
            raise PerceptionError(PerceptionReason.BAD_WEIGHTS, f"--init {config.init} has channel size "
                                  f"{start.channel_size}: train with --channel-size {start.channel_size}")
        model.load_state_dict(start.state_dict())
    model = model.to(config.device)
    optimiser = torch.optim.Adam(model.parameters(), lr=config.learning_rate)
    history: list[dict] = []
    best: dict | None = None
    start_epoch = 0
    if resume and checkpoint_path.is_file():
        state = torch.load(checkpoint_path, map_location="cpu", weights_only=False)
        if _without_device(state["config"]) != _without_device(asdict(config)):
            raise PerceptionError(PerceptionReason.BAD_CHECKPOINT, f"{checkpoint_path} was made with another configuration "
                                                    f"({state['config']}): resume with the same options or drop --resume")
        model.load_state_dict(state["model"])
        optimiser.load_state_dict(state["optimizer"])
        history, best, start_epoch = state["history"], state["best"], state["epoch"] + 1
        log(f"resuming after epoch {state['epoch'] + 1} of {config.epochs} from {checkpoint_path}")
    elif checkpoint_path.is_file():
        log(f"{checkpoint_path} exists: starting afresh (pass --resume to continue it)")

    for epoch in range(start_epoch, config.epochs if stop_after is None else min(stop_after, config.epochs)):
        rng = np.random.default_rng([config.seed, epoch])
        torch.manual_seed(config.seed * 1000 + epoch)
        lr = _learning_rate(config, epoch)
        for group in optimiser.param_groups:
            group["lr"] = lr
        order = rng.permutation(len(train_files))
        model.train()
        bar = Progress(len(order), f"epoch {epoch + 1}/{config.epochs}") if progress else None
        losses: list[float] = []
        t0 = time.monotonic()
        for b in range(0, len(order), config.batch_size):
            batch = [training_sample(read_labelled_image(train_files[i]), rng, config.augment, window=config.window,
                                     pixels_per_metre=scale, scale_jitter=config.scale_jitter)
                     for i in order[b:b + config.batch_size]]
            x = torch.from_numpy(np.stack([s[0] for s in batch])).to(config.device)
            y = torch.from_numpy(np.stack([s[1] for s in batch])).to(config.device)
            loss, _ = grasp_loss(model(x), y)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            losses.append(float(loss.detach()))
            if bar is not None:
                bar.update(min(b + config.batch_size, len(order)), f"loss {np.mean(losses[-20:]):.4f}")
        model.eval()
        val = evaluate(network_for_eval(model, f"epoch {epoch + 1}", scale), val_files) if val_files else None
        entry = {
            "epoch": epoch + 1,
            "lr": lr,
            "train_loss": float(np.mean(losses)),
            "val_raw": val["raw_accuracy"] if val else None,
            "val_corrected": val["corrected_accuracy"] if val else None,
            "val_objects": val["objects"] if val else 0,
            "seconds": round(time.monotonic() - t0, 1),
        }
        history.append(entry)
        score = (entry["val_corrected"] or 0.0, entry["val_raw"] or 0.0, -entry["train_loss"])
        if best is None or score > tuple(best["score"]):
            best = {"epoch": epoch + 1, "score": list(score)}
            save_state_dict(model, out)
        line = (f"epoch {epoch + 1}/{config.epochs} loss {entry['train_loss']:.4f} val rectangle-metric accuracy "
                f"raw {100 * (entry['val_raw'] or 0):.1f}% corrected {100 * (entry['val_corrected'] or 0):.1f}% "
                f"({entry['val_objects']} objects) lr {lr:.2e} {entry['seconds']}s best epoch {best['epoch']}")
        log(line)
        with log_path.open("a") as f:
            f.write(json.dumps(entry) + "\n")
        torch.save(on_cpu({"model": model.state_dict(), "optimizer": optimiser.state_dict(), "epoch": epoch,
                           "history": history, "best": best, "config": asdict(config)}), checkpoint_path)
    return {"history": history, "best_epoch": best["epoch"] if best else None, "checkpoint": str(checkpoint_path),
            "log": str(log_path), "pixels_per_metre": scale}


# ---------------------------------------------------------------- report


def network_latency_ms(network: GraspNetwork, frame, repeats: int = 30) -> dict:
    """Median and p90 wall time (ms) of the network's forward pass and of the whole predict() on ``frame``."""
    from perception.preprocess import preprocess

    crop = network.default_crop(frame)
    x = preprocess(frame.rgb, frame.depth, crop)
    network.infer(x)
    forward, predict = [], []
    for _ in range(repeats):
        t = time.perf_counter()
        network.infer(x)
        forward.append(time.perf_counter() - t)
        t = time.perf_counter()
        network.predict(frame, crop)
        predict.append(time.perf_counter() - t)
    return {
        "forward_median_ms": 1000 * float(np.median(forward)),
        "forward_p90_ms": 1000 * float(np.percentile(forward, 90)),
        "predict_median_ms": 1000 * float(np.median(predict)),
        "predict_p90_ms": 1000 * float(np.percentile(predict, 90)),
        "threads": torch.get_num_threads(),
    }


def accuracy_table(weights: str | Path, data_dir: str | Path, reference: str | Path | None = None,
                   latency_repeats: int = 30, pixels_per_metre: float | None = None) -> dict:
    """Held-out-object (test) and image-split (val) accuracy, raw and corrected, of ``weights`` and the reference
    checkpoint on the same images, plus the network latency of both on one test frame. ``pixels_per_metre``:
    the scale ``weights`` were trained at, when its metadata is not written yet (``sample_scale``)."""
    test_files = list_images(data_dir, "test")
    val_files = list_images(data_dir, "val")
    rows = {}
    models = {"ours": Path(weights)}
    if reference is not None and Path(reference).is_file():
        models["reference"] = Path(reference)
    frame = frame_of(read_labelled_image(test_files[0]))
    for name, path in models.items():
        network = GraspNetwork.load(path)
        if name == "ours" and pixels_per_metre is not None:
            network.pixels_per_metre = pixels_per_metre
        rows[name] = {
            "weights": str(path),
            "channel_size": network.channel_size,
            "test_held_out_objects": evaluate(network, test_files, held_out_only=True),
            "test_held_out_objects_object_crop": evaluate(network, test_files, held_out_only=True, crop_mode="object"),
            "val_image_split": evaluate(network, val_files),
            "latency": network_latency_ms(network, frame, latency_repeats),
        }
    return rows


def format_table(rows: dict) -> str:
    """The accuracy table as Markdown."""
    lines = ["| network | split | images | objects | raw | corrected (executive, 25 px margin) | "
             "corrected (label margin) | forward ms (median) |",
             "|---|---|---|---|---|---|---|---|"]
    for name, row in rows.items():
        for split in ("test_held_out_objects", "test_held_out_objects_object_crop", "val_image_split"):
            r = row[split]
            lines.append(f"| {name} (ch{row['channel_size']}) | {split} | {r['images']} | {r['objects']} | "
                         f"{100 * r['raw_accuracy']:.1f}% | {100 * r['corrected_accuracy']:.1f}% | "
                         f"{100 * r['corrected_label_margin_accuracy']:.1f}% | "
                         f"{row['latency']['forward_median_ms']:.1f} |")
    return "\n".join(lines)


def training_images(data_folder: Path, config: TrainConfig, split: str) -> list[Path]:
    """The images of ``split`` that training reads: the data folder's, then those of ``config.extra_data``."""
    files = [rgb for folder in (data_folder, *config.extra_data) for rgb in list_images(folder, split)]
    if split == "train" and not files:
        raise PerceptionError(PerceptionReason.BAD_DATASET, f"{data_folder}/train holds no *_RGB.png images: generate the data first")
    return files


def sample_scale(data_folder: Path, config: TrainConfig) -> float:
    """The table's pixels per metre every training sample is shown at (and the weights' metadata names):
    that of the ``config.init`` weights when fine-tuning, so the network keeps the scale it learnt, else the
    training images' own (the median over them: one value when one camera took them all; the randomised
    world's cameras each have their own)."""
    start = training_scale_of(Path(config.init)) if config.init is not None else None
    if start is not None:
        return start
    # The rendered sets' cameras are calibrated: K and the pose give the scale without reading any pixel.
    scales = [table_pixels_per_metre(None, *read_camera(rgb)) for rgb in training_images(data_folder, config, "train")]
    return float(np.median(scales))


def weights_metadata(weights: Path, config: TrainConfig, result: dict, table: dict, data_manifest: dict,
                     commands: list[str], pixels_per_metre: float) -> dict:
    """The metadata file shipped beside the weights."""
    import hashlib

    post = PostprocessParams()
    model = GenerativeResnet(INPUT_CHANNELS, config.channel_size)
    return {
        "architecture": "GenerativeResnet (GR-ConvNet v2, perception.grasp_net), 4 input channels",
        "channel_size": config.channel_size,
        "parameters": int(sum(p.numel() for p in model.parameters())),
        "input": {
            "size": NET_INPUT_SIZE,
            "channels": ["depth", "R", "G", "B"],
            "crop": "centred square showing the table at pixels_per_metre, resized to 224 px (GraspNetwork.default_crop)",
            "pixels_per_metre": pixels_per_metre,
            "normalisation": "depth in m, holes filled with the nearest reading, minus its mean, clipped to [-1, 1]; "
                             "RGB / 255 minus the mean over all pixels and channels (perception.preprocess)",
        },
        "outputs": {
            "angle": "cos(2a), sin(2a) with a counter-clockwise (y up), as the original GR-ConvNet; "
                     "perception.postprocess returns theta = -a",
            "width_scale_px": post.width_scale_px,
            "postprocess": asdict(post),
        },
        "training": {**asdict(config), "best_epoch": result.get("best_epoch"), "history": result.get("history")},
        "data": {k: v for k, v in data_manifest.items() if k != "trials"}
        | {"trials": {k: v for k, v in data_manifest.get("trials", {}).items() if k != "trials"}},
        "commands": commands,
        "accuracy": table,
        "sha256": hashlib.sha256(Path(weights).read_bytes()).hexdigest(),
    }

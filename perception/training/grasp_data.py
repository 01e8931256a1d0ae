"""Training data for the grasp network: rendered workcell scenes with analytic antipodal grasp labels.

Each image is a top-down RGB-D frame of a seeded simulated scene (single,
cluttered or stacked). Every visible object gets parallel-jaw grasp labels from
an analytic test on its ground-truth mask and the depth map:

- every candidate axis (centres on a grid over the object, 12 directions) is
  tested at a grip height: half way up the object's local top, at most
  ``grip_depth`` below it (quantised to 5 mm); the object's *solid* region is
  its mask where the surface is at least that high;
- each finger is a flat pad ``jaw_size`` wide, lowered just beyond the solid
  run the axis crosses and closed inwards: it touches the farthest end of that
  run within its width; the grasp is too wide when the run does not end within
  the gripper's reach;
- at both contacts the contour must be straight (a flat pad on a corner turns
  the object instead of holding it) and its outward normal must lie inside the
  friction cone of the closing direction (half-angle ``atan(friction)``);
- the contact distance must be at most ``max_contact_width`` (wider grasps
  close with barely bent fingers whose tips sit higher and slide over the
  object) and, plus a margin on each side, fit the gripper's maximum opening,
  in metres at the grip height;
- the strip where each pad is lowered and closes must be free of anything
  higher than the fingertips, read from the depth map (neighbours, stacked
  objects, the object's own other parts);
- the label's grip height is that of the highest surface between the contacts.

A sample of the labels is then checked by simulated pick trials through the
real arm (close there, lift, ``held``), and the count and success rate are
recorded in the manifest.

The files follow the Jacquard layout (``*_RGB.png``, ``*_perfect_depth.tiff``,
``*_mask.png``, ``*_grasps.txt`` with ``x;y;theta;w;h`` per line, theta in
degrees in the image convention of :class:`perception.types.Grasp2D`), plus
``*_objects.json`` with the camera, the per-object labels and the object split.
The depth file holds what the simulated sensor measured (noise and holes on),
not a perfect depth: the network must learn from the camera it will see.

``GeneratorParams.world = "randomised"`` renders every scene in shape variants and in the world of its seed
(colours, textures, light, its own camera pose and the stereo sensor's faults: hardware.sim.randomised);
``targets`` gives scene k an object of ``targets[k % len(targets)]``, e.g. the household families, of which
``HELD_OUT_FAMILIES`` go to the test split only. Training resamples every image to one pixel scale
(``grasp_training.training_sample``), as the executive does with every frame.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np

from hardware.sim.scenes import HELD_OUT_SHAPE_EVERY
from perception.errors import PerceptionError, PerceptionReason
from perception.lift import SUPPORT_NOISE, LiftParams, heights_above_table, lift_grasp, pixel_ray_depth_at_height
from perception.types import Grasp2D


@dataclass(frozen=True)
class LabelParams:
    """Parameters of the analytic antipodal test (metres, radians, pixels where named)."""

    friction: float = 0.5  # conservative: the sim's contact friction is 1.0
    margin: float = 0.01  # free travel added on each side of the contacts
    max_opening: float = 0.12  # the Jaco2's fingertip opening (jaco2.toml gripper.max_opening)
    # The shipped weights were trained on labels with these two bounds. Its trial checks: thin-part
    # pinches (openings about 4 cm) held 6 of 27 times, 8 cm openings 28 of 43. A second data set with
    # contacts in [0.025, 0.095] m held 35 of 60 trials, but the network trained on it matched its
    # labels less well after correction (see perception/weights/grasp_net.json, "experiments").
    min_contact_width: float = 0.008
    max_contact_width: float = 0.075  # wider grasps close with barely bent fingers whose tips sit higher
    jaw_size: float = 0.02  # finger pad width across the grasp axis
    pad_thickness: float = 0.012  # finger depth along the grasp axis, behind the pad
    grip_depth: float = 0.025  # how far below the object's top the fingertips close, at most
    tip_below_grip: float = 0.005  # fingertips reach this far below the grip height
    min_tip_height: float = 0.004  # but never lower above the table (nor is table noise an obstacle)
    min_visible_pixels: int = 60
    centre_stride_px: int = 3
    n_angles: int = 12
    max_labels_per_object: int = 120
    normal_window_px: int = 4  # half-size of the window the contour normal is fitted in
    min_straightness: float = 0.7  # contours less straight than this at a contact are corners


@dataclass(frozen=True)
class GraspLabel:
    """One labelled grasp: centre (u, v) px, angle rad (from +u towards +v, in (-pi/2, pi/2]),
    opening px (contacts plus margins, the Jacquard ``w``), jaw size px (``h``), opening m, grip height m."""

    u: float
    v: float
    angle: float
    opening_px: float
    jaw_px: float
    opening_m: float
    grip_height: float

    def jacquard_line(self) -> str:
        return f"{self.u:.2f};{self.v:.2f};{math.degrees(self.angle):.2f};{self.opening_px:.2f};{self.jaw_px:.2f}"


def _sample(image: np.ndarray, u: np.ndarray, v: np.ndarray, outside):
    """Nearest-pixel lookup with a fill value outside the image."""
    h, w = image.shape
    ui = np.rint(u).astype(np.int64)
    vi = np.rint(v).astype(np.int64)
    inside = (ui >= 0) & (ui < w) & (vi >= 0) & (vi < h)
    out = np.full(u.shape, outside, dtype=image.dtype)
    out[inside] = image[vi[inside], ui[inside]]
    return out


def grip_heights(heights: np.ndarray, mask: np.ndarray, lowest: float, params: LabelParams) -> np.ndarray:
    """Per pixel, the height at which fingertips centred there close: half way up the object's local top,
    but at most ``grip_depth`` below it (local top = highest surface of the object within a jaw's reach)."""
    top = np.where(mask, np.nan_to_num(heights, nan=0.0), 0.0).astype(np.float32)
    local_top = cv2.dilate(top, np.ones((7, 7), np.uint8))
    return np.maximum(lowest + 0.5 * np.maximum(local_top - lowest, 0.0), local_top - params.grip_depth)


GRIP_LEVEL_STEP = 0.005  # m: grasps are tested at grip heights quantised to this step


def label_object(
    object_mask: np.ndarray,
    heights: np.ndarray,
    lowest: float,
    K: np.ndarray,
    T_base_camera: np.ndarray,
    params: LabelParams = LabelParams(),
    rng: np.random.Generator | None = None,
) -> list[GraspLabel]:
    """Antipodal parallel-jaw grasps on one object (see the module docstring for the test).

    object_mask: HxW bool ground-truth visible pixels of the object; heights: HxW
    heights above the table of every pixel (all objects, NaN = no depth);
    lowest: the object's lowest point above the table (m, ground truth).
    Every candidate centre is tested at its own grip height (quantised to
    ``GRIP_LEVEL_STEP``), so tall parts and low parts of one object each get
    grasps at a sensible depth. Returns at most ``max_labels_per_object``
    labels (a seeded subsample).
    """
    mask = np.asarray(object_mask, dtype=bool)
    if mask.sum() < params.min_visible_pixels or not np.isfinite(heights[mask]).any():
        return []
    vs, us = np.nonzero(mask)
    u_c, v_c = float(us.mean()), float(vs.mean())
    px = K[0, 0] / pixel_ray_depth_at_height(u_c, v_c, float(np.nanmedian(heights[mask])), K, T_base_camera)
    max_contact_px = (params.max_opening - 2 * params.margin) * px
    # Work in a window around the object that holds every pad position.
    reach = int(math.ceil(max_contact_px + (params.margin + params.pad_thickness + params.jaw_size) * px)) + 2
    h_img, w_img = mask.shape
    r0, r1 = max(vs.min() - reach, 0), min(vs.max() + reach + 1, h_img)
    c0, c1 = max(us.min() - reach, 0), min(us.max() + reach + 1, w_img)
    mask = mask[r0:r1, c0:c1]
    hts = np.nan_to_num(heights[r0:r1, c0:c1], nan=0.0)
    levels = np.floor(grip_heights(hts, mask, lowest, params) / GRIP_LEVEL_STEP + 1e-3) * GRIP_LEVEL_STEP

    labels: list[GraspLabel] = []
    for level in np.unique(levels[mask]):
        solid = mask & (hts >= level)
        centres_here = solid & (levels == level)
        cv_, cu = np.nonzero(centres_here)
        keep = ((cu + c0) % params.centre_stride_px == 0) & ((cv_ + r0) % params.centre_stride_px == 0)
        if not keep.any() or solid.sum() < params.min_visible_pixels // 2:
            continue
        centres = np.stack([cu[keep], cv_[keep]], axis=1).astype(np.float64)
        metres_per_px = pixel_ray_depth_at_height(u_c, v_c, float(level), K, T_base_camera) / K[0, 0]
        for g in _antipodal_grasps(solid, hts, centres, float(level), metres_per_px, params):
            # The fingertips close at the grip height of the highest point between the contacts
            # (never lower than the tested level, whose wider solid region the test already cleared).
            chord_grip = lowest + 0.5 * max(g[6] - lowest, 0.0), g[6] - params.grip_depth
            labels.append(GraspLabel(float(g[0] + c0), float(g[1] + r0), *g[2:6], max(float(level), *chord_grip)))
    labels = _dedupe(labels)
    if len(labels) > params.max_labels_per_object:
        rng = rng or np.random.default_rng(0)
        pick = np.sort(rng.choice(len(labels), params.max_labels_per_object, replace=False))
        labels = [labels[i] for i in pick]
    return labels


def _contour_normals(solid: np.ndarray, window_px: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pixel: the outward unit normal (u, v) of the region's contour and how straight the contour is there.

    The normal is the minor axis of the boundary pixels inside a window (their
    second moments), turned outwards; straightness = 1 - minor/major eigenvalue
    ratio is near 1 on faces and gentle curves, and drops at corners.
    """
    region = solid.astype(np.uint8)
    boundary = (region - cv2.erode(region, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT,
                                   borderValue=0)).astype(np.float32)
    h, w = solid.shape
    u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    k = (2 * window_px + 1, 2 * window_px + 1)

    def window_sum(x):
        return cv2.boxFilter(x, -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)

    m0 = np.maximum(window_sum(boundary), 1e-6)
    mu, mv = window_sum(boundary * u) / m0, window_sum(boundary * v) / m0
    cuu = window_sum(boundary * u * u) / m0 - mu * mu
    cvv = window_sum(boundary * v * v) / m0 - mv * mv
    cuv = window_sum(boundary * u * v) / m0 - mu * mv
    half_trace = (cuu + cvv) / 2
    root = np.sqrt(np.maximum(((cuu - cvv) / 2) ** 2 + cuv ** 2, 0.0))
    major, minor = half_trace + root, half_trace - root
    straightness = np.where(major > 1e-6, 1.0 - minor / np.maximum(major, 1e-6), 0.0).astype(np.float32)
    # Eigenvector of the minor eigenvalue: perpendicular to the contour's direction.
    tangent_angle = 0.5 * np.arctan2(2 * cuv, cuu - cvv)
    nu, nv = -np.sin(tangent_angle), np.cos(tangent_angle)
    # Outwards = down the region's (blurred) gradient.
    blurred = cv2.GaussianBlur(region.astype(np.float32), (0, 0), 1.5)
    gv, gu = np.gradient(blurred)
    flip = np.where(nu * gu + nv * gv > 0, -1.0, 1.0)
    return (nu * flip).astype(np.float32), (nv * flip).astype(np.float32), straightness


def _antipodal_grasps(solid: np.ndarray, hts: np.ndarray, centres: np.ndarray, h_grip: float, metres_per_px: float,
                      params: LabelParams) -> list[tuple[float, ...]]:
    """(u, v, angle, opening px, jaw px, opening m, top m) of the candidate axes through ``centres`` that pass the
    test on the ``solid`` region (the object's pixels at least ``h_grip`` high); top: the highest surface on the
    axis between the contacts."""
    px = 1.0 / metres_per_px
    max_contact_px = (params.max_opening - 2 * params.margin) * px
    jaw_px = params.jaw_size * px
    margin_px = params.margin * px
    angles = np.arange(params.n_angles) * (math.pi / params.n_angles) - math.pi / 2 + math.pi / params.n_angles
    step = 1.0
    t = np.arange(0.0, max_contact_px + 2.0, step)  # beyond the largest possible half-span: material there = too wide
    s = np.linspace(-jaw_px / 2, jaw_px / 2, 5)
    sweep = np.arange(1.0, margin_px + params.pad_thickness * px, 1.0)

    normal_u, normal_v, straightness = _contour_normals(solid, params.normal_window_px)
    cos_cone = math.cos(math.atan(params.friction))
    # Where a pad is lowered and closes, nothing may be higher than the fingertips: neither
    # neighbours nor other parts of this object.
    obstacle = hts >= max(h_grip - params.tip_below_grip, params.min_tip_height)
    order = np.argsort(np.abs(s))

    out = []
    for theta in angles:
        d = np.array([math.cos(theta), math.sin(theta)])
        n = np.array([-d[1], d[0]])
        contact = {}
        top = np.zeros(len(centres))
        ok = np.ones(len(centres), dtype=bool)
        for side in (+1.0, -1.0):
            # (N, S, T) sample points along the pad's closing path on this side.
            pu = centres[:, 0, None, None] + side * d[0] * t[None, None, :] + n[0] * s[None, :, None]
            pv = centres[:, 1, None, None] + side * d[1] * t[None, None, :] + n[1] * s[None, :, None]
            inside = _sample(solid, pu, pv, False)
            # Each pad line meets the end of the first solid run it crosses going outwards; the pad,
            # lowered just beyond the farthest of these ends and closing inwards, touches there first.
            started = np.cumsum(inside, axis=2) > 0
            ended = started & ~inside
            never_ends = started[:, :, -1] & ~ended.any(axis=2)
            ok &= ~never_ends.any(axis=1)  # solid up to the end of the search: wider than the gripper
            last = np.where(ended.any(axis=2), np.argmax(ended, axis=2) - 1, -1)
            reach = last.max(axis=1)
            # Among the pad lines that touch first, the one nearest the axis gives the contact.
            touching = last >= reach[:, None] - 1
            first_touch = order[np.argmax(touching[:, order], axis=1)]
            t_contact = t[np.clip(reach, 0, None)]
            axis_heights = _sample(hts, pu[:, len(s) // 2], pv[:, len(s) // 2], 0.0)
            top = np.maximum(top, np.where(t[None, :] <= t_contact[:, None], axis_heights, 0.0).max(axis=1))
            cu = centres[:, 0] + side * d[0] * t_contact + n[0] * s[first_touch]
            cv_ = centres[:, 1] + side * d[1] * t_contact + n[1] * s[first_touch]
            nu = _sample(normal_u, cu, cv_, 0.0)
            nv = _sample(normal_v, cu, cv_, 0.0)
            outward_dot_axis = nu * side * d[0] + nv * side * d[1]
            # A corner has no contact normal: a pad meeting it turns the object instead of holding it.
            ok &= (_sample(straightness, cu, cv_, 0.0) >= params.min_straightness) & (outward_dot_axis >= cos_cone)
            # The strip the pad sweeps from its open position to the contact must be free.
            sweep_t = t_contact[:, None] + sweep[None, :]
            su = centres[:, 0, None, None] + side * d[0] * sweep_t[:, None, :] + n[0] * s[None, :, None]
            sv = centres[:, 1, None, None] + side * d[1] * sweep_t[:, None, :] + n[1] * s[None, :, None]
            ok &= ~_sample(obstacle, su, sv, True).reshape(len(centres), -1).any(axis=1)
            contact[side] = t_contact
        width_px = contact[1.0] + contact[-1.0]
        width_m = width_px * metres_per_px
        ok &= (width_m >= params.min_contact_width) & (width_m <= params.max_contact_width)
        ok &= width_m + 2 * params.margin <= params.max_opening
        for i in np.nonzero(ok)[0]:
            mid = centres[i] + d * (contact[1.0][i] - contact[-1.0][i]) / 2
            out.append((float(mid[0]), float(mid[1]), float(theta), float(width_px[i] + 2 * margin_px), float(jaw_px),
                        float(width_m[i] + 2 * params.margin), float(top[i])))
    return out


def _dedupe(labels: list[GraspLabel]) -> list[GraspLabel]:
    """Drop labels whose centre (to the pixel), angle and opening repeat (many centres slide to the same midpoint)."""
    seen = set()
    out = []
    for g in labels:
        key = (round(g.u), round(g.v), round(math.degrees(g.angle)), round(g.opening_px))
        if key not in seen:
            seen.add(key)
            out.append(g)
    return out


SPLITS = ("train", "val", "test")
TIFF_DEFLATE = 8  # lossless Adobe deflate
DATA_FORMAT = "grasp-executive-grasp-data/1"


@dataclass(frozen=True)
class ObjectLabels:
    """The labels of one object in one image, and whether it belongs to the held-out objects."""

    index: int  # value of the object in the image's ``*_segmentation.png`` is index + 1
    name: str
    category: str
    held_out: bool
    grasps: tuple[GraspLabel, ...]


@dataclass(frozen=True)
class LabelledImage:
    """One rendered frame with its ground truth, as stored on disk."""

    stem: str
    rgb: np.ndarray  # HxWx3 uint8
    depth: np.ndarray  # HxW float32 m, as the simulated sensor measured it (0 = hole)
    segmentation: np.ndarray  # HxW uint8: 0 = table / background, k + 1 = object k
    K: np.ndarray
    T_base_camera: np.ndarray
    objects: tuple[ObjectLabels, ...]
    scene: dict = field(default_factory=dict)

    def object_mask(self, index: int) -> np.ndarray:
        return self.segmentation == index + 1

    def all_grasps(self) -> list[GraspLabel]:
        return [g for obj in self.objects for g in obj.grasps]


def write_labelled_image(folder: str | Path, image: LabelledImage) -> Path:
    """Write one image in the Jacquard layout (plus ``*_objects.json`` and ``*_segmentation.png``); returns the RGB path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    base = folder / image.stem
    rgb_path = Path(f"{base}_RGB.png")
    cv2.imwrite(str(rgb_path), cv2.cvtColor(image.rgb, cv2.COLOR_RGB2BGR))
    depth = np.nan_to_num(np.asarray(image.depth, dtype=np.float32), nan=0.0)
    cv2.imwrite(f"{base}_perfect_depth.tiff", depth, [cv2.IMWRITE_TIFF_COMPRESSION, TIFF_DEFLATE])
    labelled = np.zeros(image.segmentation.shape, dtype=np.uint8)
    for obj in image.objects:
        if obj.grasps:
            labelled[image.object_mask(obj.index)] = 255
    cv2.imwrite(f"{base}_mask.png", labelled)
    cv2.imwrite(f"{base}_segmentation.png", image.segmentation.astype(np.uint8))
    Path(f"{base}_grasps.txt").write_text("".join(g.jacquard_line() + "\n" for g in image.all_grasps()))
    meta = {
        "format": DATA_FORMAT,
        "K": np.asarray(image.K).tolist(),
        "T_base_camera": np.asarray(image.T_base_camera).tolist(),
        "scene": image.scene,
        "objects": [
            {
                "index": obj.index,
                "name": obj.name,
                "category": obj.category,
                "held_out": obj.held_out,
                "grasps": [{k: round(v, 5) for k, v in asdict(g).items()} for g in obj.grasps],
            }
            for obj in image.objects
        ],
    }
    Path(f"{base}_objects.json").write_text(json.dumps(meta, separators=(",", ":")))
    return rgb_path


def _image_metadata(rgb_path: str | Path) -> tuple[str, dict]:
    """(path without ``_RGB.png``, the ``*_objects.json`` beside it) of an image of a grasp data set."""
    rgb_path = Path(rgb_path)
    if not rgb_path.name.endswith("_RGB.png"):
        raise PerceptionError(PerceptionReason.BAD_DATASET, f"{rgb_path}: not a *_RGB.png file of a grasp data set")
    base = str(rgb_path)[: -len("_RGB.png")]
    try:
        return base, json.loads(Path(f"{base}_objects.json").read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise PerceptionError(PerceptionReason.BAD_DATASET, f"{base}_objects.json: cannot read the image's labels ({exc}); regenerate the data") from exc


def read_camera(rgb_path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(K, T_base_camera) of an image of a grasp data set, without reading its pixels."""
    _, meta = _image_metadata(rgb_path)
    return np.array(meta["K"]), np.array(meta["T_base_camera"])


def read_labelled_image(rgb_path: str | Path) -> LabelledImage:
    """Read an image written by :func:`write_labelled_image` (give its ``*_RGB.png`` path)."""
    rgb_path = Path(rgb_path)
    base, meta = _image_metadata(rgb_path)
    bgr = cv2.imread(str(rgb_path), cv2.IMREAD_COLOR)
    depth = cv2.imread(f"{base}_perfect_depth.tiff", cv2.IMREAD_UNCHANGED)
    seg = cv2.imread(f"{base}_segmentation.png", cv2.IMREAD_UNCHANGED)
    if bgr is None or depth is None or seg is None:
        raise PerceptionError(PerceptionReason.BAD_DATASET, f"{base}: RGB, depth or segmentation file missing or unreadable; regenerate the data")
    objects = tuple(
        ObjectLabels(
            index=o["index"],
            name=o["name"],
            category=o["category"],
            held_out=o["held_out"],
            grasps=tuple(GraspLabel(**g) for g in o["grasps"]),
        )
        for o in meta["objects"]
    )
    return LabelledImage(
        stem=Path(base).name,
        rgb=cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB),
        depth=depth.astype(np.float32),
        segmentation=seg,
        K=np.array(meta["K"]),
        T_base_camera=np.array(meta["T_base_camera"]),
        objects=objects,
        scene=meta.get("scene", {}),
    )


def list_images(data_dir: str | Path, split: str) -> list[Path]:
    """The ``*_RGB.png`` files of one split of a generated data set, in a fixed order."""
    folder = Path(data_dir) / split
    if not folder.is_dir():
        raise PerceptionError(PerceptionReason.BAD_DATASET, f"{folder}: no '{split}' split here; generate data with `executive train-grasp-net --generate N --data {data_dir}`")
    return sorted(folder.glob("*_RGB.png"))


# Household families kept out of grasp training (``train-grasp-net --objects household``), so that click mode
# on them measures unseen families: one container, the balls and the tools.
HELD_OUT_FAMILIES = ("bowl", "ball", "tool")


@dataclass(frozen=True)
class GeneratorParams:
    """What :func:`generate_dataset` renders. Image k is scene ``scene_kinds[k % 3]`` built with seed ``seed * 100000 + k``.

    Object split: held-out objects (the categories in ``held_out_categories``
    and every random shape whose index is a multiple of ``held_out_shape_every``)
    never appear in a train or val image; test images hold at least one of them
    and only those are evaluated. Image split: val images hold training objects
    only, in scenes the network never trained on.
    """

    n_train: int = 900
    n_val: int = 100
    n_test: int = 200
    seed: int = 0
    scene_kinds: tuple[str, ...] = ("single", "cluttered", "stacked")
    held_out_categories: tuple[str, ...] = ("dinosaur", "mango")
    held_out_shape_every: int = HELD_OUT_SHAPE_EVERY
    val_fraction: float = 0.1  # share of held-out-free scenes that go to val (until it is full)
    depth_noise: bool = True  # off only for the test fixtures, whose noise-free depth compresses to almost nothing
    labels: LabelParams = field(default_factory=LabelParams)
    # "randomised": every scene in shape variants and in the WorldVariation of its seed (hardware.sim.randomised)
    world: str = "plain"
    # Scene k holds an object of targets[k % len(targets)] (e.g. the household FAMILIES); () = the scene's own draw.
    targets: tuple[str, ...] = ()


def shape_index(urdf: str | None) -> int | None:
    """Index of a pybullet random shape from its reference (``.../random_urdfs/007/007.urdf`` -> 7)."""
    if not urdf or "random_urdfs/" not in urdf:
        return None
    return int(Path(urdf).stem)


def is_held_out(category: str, urdf: str | None, params: GeneratorParams) -> bool:
    if category in params.held_out_categories:
        return True
    index = shape_index(urdf)
    return index is not None and index % params.held_out_shape_every == 0


def label_frame(frame, segmentation: np.ndarray, objects, lowest_heights, held_out_flags, params: LabelParams,
                rng: np.random.Generator) -> tuple[np.ndarray, tuple[ObjectLabels, ...]]:
    """Label every visible object of a frame; returns (uint8 object-index segmentation, labels per object).

    segmentation: HxW int of object ids (the workcell's SceneObject.id, -1 elsewhere);
    objects: SceneObject-like items with id, name and category, in scene order.
    """
    heights = heights_above_table(frame.depth, frame.K, frame.T_base_camera)
    seg_out = np.zeros(segmentation.shape, dtype=np.uint8)
    labelled = []
    for index, (obj, lowest, held_out) in enumerate(zip(objects, lowest_heights, held_out_flags)):
        mask = segmentation == obj.id
        seg_out[mask] = index + 1
        grasps = label_object(mask, heights, lowest, frame.K, frame.T_base_camera, params, rng)
        labelled.append(ObjectLabels(index, obj.name, obj.category, bool(held_out), tuple(grasps)))
    return seg_out, tuple(labelled)


def _target(params: GeneratorParams, k: int) -> str | None:
    return params.targets[k % len(params.targets)] if params.targets else None


def _scene(params: GeneratorParams, k: int, kind: str, scene_seed: int):
    """Image k's scene and the variation that dresses it (None in the plain world)."""
    from hardware.sim.randomised import world_scene

    return world_scene(params.world, kind, scene_seed, category=_target(params, k))


def _plan_splits(params: GeneratorParams):
    """Yield (k, scene kind, scene seed, (spec, variation), split) for the images to render, deterministically."""
    from hardware.errors import SceneError

    want = {"train": params.n_train, "val": params.n_val, "test": params.n_test}
    have = dict.fromkeys(SPLITS, 0)
    rng = np.random.default_rng([params.seed, 11])
    k = 0
    while any(have[s] < want[s] for s in SPLITS):
        kind = params.scene_kinds[k % len(params.scene_kinds)]
        scene_seed = params.seed * 100000 + k
        try:
            scene = _scene(params, k, kind, scene_seed)
        except SceneError:  # no stable arrangement for this seed: the plan simply moves on
            k += 1
            continue
        held = [is_held_out(o.category, o.urdf, params) for o in scene[0].objects]
        to_val = rng.random() < params.val_fraction
        split = None
        if any(held):
            split = "test" if have["test"] < want["test"] else None
        elif to_val and have["val"] < want["val"]:
            split = "val"
        elif have["train"] < want["train"]:
            split = "train"
        elif have["val"] < want["val"]:
            split = "val"
        if split is not None:
            have[split] += 1
            yield k, kind, scene_seed, scene, split
        k += 1
        if k > 50 * sum(want.values()) + 1000:
            raise PerceptionError(PerceptionReason.BAD_GENERATOR, f"grasp data: could not fill the splits {want} from {k} scenes: "
                                                   "hold out fewer objects")


def render_scene(spec, seed: int, depth_noise: bool = True, pose=None, variation=None):
    """(frame, segmentation of object ids, SceneObjects, lowest point of each object) of a scene, as the
    workcell's camera sees it (or a camera at ``pose``, a hardware.sim.randomised.CameraPose), or dressed
    and seen as ``variation`` (a hardware.sim.randomised.WorldVariation) has it, as ``SimWorkcell`` does.

    The same objects, settling time and camera (noise seeded with ``seed``) as
    ``SimWorkcell(spec, seed)``, without loading the arm: it stands outside the
    camera's view at its home pose and touches nothing, and loading it takes
    most of a workcell's start-up time.
    """
    import pybullet

    from hardware.sim.camera import SimCamera
    from hardware.sim.workcell import SETTLE_S, load_scene_objects, object_segmentation
    from hardware.sim.world import SimWorld

    world = SimWorld()
    try:
        objects = load_scene_objects(world, spec)
        if variation is None:
            camera = SimCamera(world, noise=depth_noise, seed=seed, **(asdict(pose) if pose else {}))
        else:
            camera = SimCamera(world, noise=depth_noise, seed=seed, **asdict(variation.camera),
                               light=variation.render_light(), depth_model=variation.depth_model)
            variation.dress(world.client, [o.body_id for o in objects], world.table_id)
        world.advance(SETTLE_S)
        frame = camera.capture()
        segmentation = object_segmentation(camera, objects)
        lowest = [float(pybullet.getAABB(o.body_id, -1, physicsClientId=world.client)[0][2]) for o in objects]
    finally:
        world.close()
    return frame, segmentation, objects, lowest


def manifest_path(data_dir: str | Path) -> Path:
    return Path(data_dir) / "manifest.json"


def generate_dataset(data_dir: str | Path, params: GeneratorParams = GeneratorParams(), log=print,
                     progress=None, shard: tuple[int, int] = (0, 1)) -> dict:
    """Render and label the data set into ``data_dir`` (train/, val/, test/ and manifest.json).

    Resumable: images already on disk are kept (the plan is deterministic, so
    a resumed run writes exactly what an uninterrupted one would).
    ``shard=(i, n)`` renders only every n-th planned image starting at i (run
    n processes side by side, then once more without a shard to write the
    manifest). ``progress(done, total)`` is called after every image.
    """
    data_dir = Path(data_dir)
    data_dir.mkdir(parents=True, exist_ok=True)
    total = params.n_train + params.n_val + params.n_test
    counts = {s: {"images": 0, "objects": 0, "labelled_objects": 0, "grasps": 0, "held_out_objects": 0} for s in SPLITS}
    scenes_considered = 0
    plan_file = data_dir / "plan.json"
    saved = json.loads(plan_file.read_text()) if plan_file.is_file() else None
    if saved is not None and saved["params"] == _jsonable(asdict(params)):
        plan = ((k, kind, scene_seed, None, split) for k, kind, scene_seed, split in saved["images"])
        scenes_considered = saved["scenes_considered"]
    else:
        saved = None
        plan = _plan_splits(params)
    planned = []
    for done, (k, kind, scene_seed, scene, split) in enumerate(plan, start=1):
        planned.append((k, kind, scene_seed, split))
        scenes_considered = max(scenes_considered, k + 1)
        stem = f"{k:06d}_{kind}"
        objects_file = data_dir / split / f"{stem}_objects.json"
        if (done - 1) % shard[1] != shard[0]:
            continue
        if objects_file.is_file():
            image = read_labelled_image(data_dir / split / f"{stem}_RGB.png")
        else:
            spec, variation = scene if scene is not None else _scene(params, k, kind, scene_seed)
            frame, segmentation, objects, lowest = render_scene(spec, scene_seed, params.depth_noise, variation=variation)
            held = [is_held_out(o.category, o.spec.urdf, params) for o in objects]
            rng = np.random.default_rng([params.seed, k, 3])
            seg, labelled = label_frame(frame, segmentation, objects, lowest, held, params.labels, rng)
            image = LabelledImage(stem, frame.rgb, frame.depth, seg, frame.K, frame.T_base_camera, labelled,
                                  scene={"kind": kind, "seed": scene_seed, "world": params.world,
                                         "target": _target(params, k), "spec": spec.to_json()})
            write_labelled_image(data_dir / split, image)
        c = counts[split]
        c["images"] += 1
        c["objects"] += len(image.objects)
        c["labelled_objects"] += sum(1 for o in image.objects if o.grasps)
        c["grasps"] += sum(len(o.grasps) for o in image.objects)
        c["held_out_objects"] += sum(1 for o in image.objects if o.held_out and o.grasps)
        if progress is not None:
            progress(done, total)
    if saved is None:
        temporary = plan_file.with_suffix(f".{shard[0]}.tmp")
        temporary.write_text(json.dumps({"params": _jsonable(asdict(params)), "scenes_considered": scenes_considered,
                                         "images": planned}))
        temporary.replace(plan_file)
    if shard[1] > 1:
        return {"shard": list(shard), "counts": counts}
    manifest = {
        "format": DATA_FORMAT,
        "layout": "Jacquard: <split>/<stem>_RGB.png, _perfect_depth.tiff (float32 m as the simulated sensor measured it, "
                  "noise and holes on), _mask.png (labelled objects), _grasps.txt (x;y;theta deg;w;h px, theta from +u "
                  "towards +v); extra: _segmentation.png (object index + 1) and _objects.json (camera, per-object labels)",
        "label_method": "analytic antipodal test on the ground-truth mask and depth map (perception.training.grasp_data.label_object)",
        "params": _jsonable(asdict(params)),
        "scenes_considered": scenes_considered,
        "counts": counts,
    }
    old = manifest_path(data_dir)
    if old.is_file():
        previous = json.loads(old.read_text())
        if "trials" in previous:
            manifest["trials"] = previous["trials"]
    manifest_path(data_dir).write_text(json.dumps(manifest, indent=1))
    return manifest


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


# ---------------------------------------------------------------- trial checks

def trial_check_labels(data_dir: str | Path, n_trials: int, seed: int = 0, log=print, progress=None) -> dict:
    """Try ``n_trials`` labels, sampled uniformly over the labelled objects of all splits, in the simulation.

    Each trial rebuilds the image's scene, lifts the label's image grasp to a
    GraspPose with the executive's rule (perception.lift on the camera frame and
    the object's true mask: grasp height over the surface under the fingers),
    plans the pick with the motion planner (pre-grasp, approach, close, lift),
    runs it on the simulated arm and asks ``SimWorkcell.held`` (lifted >= 10 cm,
    held 2 s without slipping). The label's opening is the jaw opening.
    Labels the planner cannot reach (IK, joint limits, table clearance) are
    counted apart: they say nothing about the label. The result is stored in
    the manifest under "trials".
    """
    from hardware.sim import SimWorkcell
    from hardware.sim.randomised import world_scene
    from motion.errors import PlanningError
    from motion.execution import run_steps
    from motion.planning import PickAndPlacePlanner

    data_dir = Path(data_dir)
    candidates = []
    for split in SPLITS:
        for rgb in list_images(data_dir, split):
            image = read_labelled_image(rgb)
            candidates += [(rgb, obj.index, len(obj.grasps)) for obj in image.objects if obj.grasps]
    rng = np.random.default_rng([seed, 23])
    chosen = [candidates[i] for i in rng.choice(len(candidates), min(n_trials, len(candidates)), replace=False)]
    planner = PickAndPlacePlanner()
    results = []
    for done, (rgb, index, n_grasps) in enumerate(chosen, start=1):
        image = read_labelled_image(rgb)
        obj = image.objects[index]
        label = obj.grasps[int(rng.integers(n_grasps))]
        spec, variation = world_scene(image.scene.get("world", "plain"), image.scene["kind"], int(image.scene["seed"]),
                                      category=image.scene.get("target"))
        entry = {"image": rgb.name, "object": obj.name, "category": obj.category, "held_out": obj.held_out,
                 "label": asdict(label)}
        with SimWorkcell(spec, seed=int(image.scene["seed"]), depth_noise=True, variation=variation) as sim:
            robot = sim.robot
            grasp = Grasp2D((label.u, label.v), label.angle, label.opening_px, 1.0)
            try:
                pose = lift_grasp(grasp, robot.camera.capture(), sim.segmentation() == index,
                                  max_opening=planner.config.max_opening,
                                  params=LiftParams(min_clearance=planner.config.clearance_margin + SUPPORT_NOISE))
                plan = planner.plan(robot.arm.joint_positions(), pose.T_base_grasp, pose.opening)
            except (PlanningError, PerceptionError) as exc:
                entry.update(outcome="not_reachable", reason=exc.reason)
            else:
                run_steps(robot, list(plan.phase("pick") + plan.phase("lift")))
                entry.update(outcome="held" if sim.held(sim.objects[index], duration=2.0) else "dropped")
        results.append(entry)
        if progress is not None:
            progress(done, len(chosen))
    executed = [r for r in results if r["outcome"] != "not_reachable"]
    held = sum(r["outcome"] == "held" for r in executed)
    summary = {
        "sampled": len(results),
        "executed": len(executed),
        "held": held,
        "success_rate": held / len(executed) if executed else None,
        "not_reachable": len(results) - len(executed),
        "seed": seed,
        "criterion": "SimWorkcell.held: lifted >= 0.10 m and held 2 s without slipping, after the planner's pick and lift",
        "execution": "the label's image grasp lifted by perception.lift (the executive's grasp height rule), the label's opening",
        "trials": results,
    }
    manifest_file = manifest_path(data_dir)
    manifest = json.loads(manifest_file.read_text()) if manifest_file.is_file() else {}
    manifest["trials"] = summary
    manifest_file.write_text(json.dumps(manifest, indent=1))
    log(f"trial-checked {len(executed)} labels ({summary['not_reachable']} unreachable): held {held}"
        + (f" ({100 * held / len(executed):.1f}%)" if executed else ""))
    return summary

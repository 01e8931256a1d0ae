"""Perception latency benchmark: every step of one frame, from the camera image to a base-frame grasp.

``run(frames=50, mode="click")`` times, per frame of the simulated workcell
(``hardware.sim.SimWorkcell`` on its embedded default scene, a new target
object each frame; ``world="randomised"``: seeded single, cluttered and stacked
scenes of the randomised world in turn, every object in view the target of one
frame, where category mode's shape search runs far more often): pre-processing, the grasp network, post-processing, target
selection (``mode="click"``: the segmenter with a point prompt at a pixel
inside the object; ``mode="category"``: category mode's target, ``perception.category.find_target``:
the detector, the segmenter with its best box of the object's category and the shape
classifier's check, and the shape search where the check fails), mask-guided grasp selection,
geometric correction and the lift to 3D. ``mode=None`` skips target selection
and uses the ground-truth mask. Without hardware.sim the frames are synthetic
(a box on a textured table seen by the workcell camera of ``jaco2.toml``, see
``synthetic_box_scene``) and the mask is the box's. Latency does not depend on
the weights: with the shipped weights missing the benchmark uses a randomly
initialised network of the same architecture and says so in its output.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from hardware.types import RGBDFrame
from perception.errors import PerceptionReason

STEPS = ("preprocess", "network", "postprocess", "detection", "segmentation", "shapes", "selection", "correction", "lift")
MODES = ("click", "category")


def workcell_camera(width: int | None = None, height: int | None = None) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """(K, T_base_camera, (H, W)) of the top-down camera described in jaco2.toml (OpenCV optical frame)."""
    from hardware.robot_description import load_description

    cam = load_description().config["camera"]
    w, h = int(width or cam["width"]), int(height or cam["height"])
    f = (h / 2) / math.tan(math.radians(cam["vertical_fov_deg"]) / 2)
    K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]])
    eye, target, up = (np.asarray(cam[k], dtype=float) for k in ("position", "look_at", "up"))
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, -up)  # image "up" is -y of the optical frame
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return K, T, (h, w)


def synthetic_box_scene(seed: int = 0, size=(0.06, 0.035, 0.05), yaw: float = 0.5, centre_xy=(0.02, -0.44),
                        depth_noise: bool = True) -> tuple[RGBDFrame, np.ndarray]:
    """A box on a checkered table seen by the workcell camera, and the box's image mask (top face).

    Ray-cast: every pixel whose ray meets the box's top face sees the box,
    every other pixel the table plane z = 0. Depth gets the camera's seeded
    noise (sigma growing with distance squared) and holes.
    """
    from hardware.robot_description import load_description

    cam = load_description().config["camera"]
    rng = np.random.default_rng(seed)
    K, T, (h, w) = workcell_camera()
    us, vs = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
    rays_cam = np.stack([(us - K[0, 2]) / K[0, 0], (vs - K[1, 2]) / K[1, 1], np.ones_like(us)], axis=-1)
    rays = rays_cam @ T[:3, :3].T
    eye = T[:3, 3]

    def hit_plane(z_plane: float) -> tuple[np.ndarray, np.ndarray]:
        t = (z_plane - eye[2]) / rays[..., 2]
        return t, eye + rays * t[..., None]

    t_table, p_table = hit_plane(0.0)
    t_top, p_top = hit_plane(size[2])
    c, s = math.cos(yaw), math.sin(yaw)
    local = p_top[..., :2] - np.asarray(centre_xy)
    along, across = local[..., 0] * c + local[..., 1] * s, -local[..., 0] * s + local[..., 1] * c
    box = (np.abs(along) <= size[0] / 2) & (np.abs(across) <= size[1] / 2)

    t = np.where(box, t_top, t_table)  # ray parameter = depth along the optical axis (rays have z_cam = 1)
    depth = t.astype(np.float32)
    checker = ((np.floor(p_table[..., 0] / 0.05) + np.floor(p_table[..., 1] / 0.05)) % 2).astype(np.float32)
    rgb = np.empty((h, w, 3), dtype=np.float32)
    rgb[...] = (150 + 40 * checker)[..., None] * np.array([1.0, 0.95, 0.85])
    rgb[box] = [200, 60, 40]
    rgb += rng.normal(0, 4, rgb.shape)
    if depth_noise:
        sigma = cam.get("depth_noise_sigma_at_1m", 0.002) * depth ** 2
        depth = (depth + rng.normal(0, 1, depth.shape) * sigma).astype(np.float32)
        holes = rng.random(depth.shape) < cam.get("depth_hole_fraction", 0.002)
        depth[holes] = 0.0
    frame = RGBDFrame(np.clip(rgb, 0, 255).astype(np.uint8), depth, K, T, 0.0)
    return frame, box


WORLDS = ("plain", "randomised")
# Scene seeds of the randomised bench: apart from every evaluation's and training set's seeds.
RANDOMISED_BENCH_SEED = 9000
# An object showing fewer pixels is no target a user would point at (the category tests' bound).
MIN_TARGET_PX = 300


def _sim_frames(frames: int, seed: int, world: str = "plain", named_only: bool = False):
    """(frame, ground-truth mask, click (u, v), category) per frame from the pybullet workcell, the target
    cycling over the objects in view: the default scene ("plain"), or one randomised scene after another
    ("randomised", where ``named_only`` leaves out the distractors no category names, as category mode
    must); None when hardware.sim is not available."""
    try:
        from hardware.sim import DEFAULT_SCENE_FILE, SCENE_NAMES, SimWorkcell
        from hardware.sim.export import click_pixel
        from hardware.sim.objects import CATEGORIES
        from hardware.sim.randomised import world_scene
    except ImportError:
        return None
    out = []
    if world == "plain":
        with SimWorkcell(scene=DEFAULT_SCENE_FILE, seed=seed) as cell:
            ids = cell.segmentation()
            for i in range(frames):
                target = cell.objects[i % len(cell.objects)]
                frame = cell.robot.camera.capture()
                mask = ids == target.id
                out.append((frame, mask, click_pixel(mask), target.category))
                cell.robot.advance(1.0 / 30)
        return out
    scene_index = 0
    while len(out) < frames:
        scene_seed = RANDOMISED_BENCH_SEED + seed * 100 + scene_index
        spec, variation = world_scene("randomised", SCENE_NAMES[scene_index % len(SCENE_NAMES)], scene_seed)
        with SimWorkcell(scene=spec, seed=scene_seed, variation=variation) as cell:
            ids = cell.segmentation()
            for target in cell.objects:
                mask = ids == target.id
                named = target.category in CATEGORIES or not named_only
                if named and np.count_nonzero(mask) >= MIN_TARGET_PX and len(out) < frames:
                    out.append((cell.robot.camera.capture(), mask, click_pixel(mask), target.category))
        scene_index += 1
    return out


def _timed(fn, step: str, spent: dict):
    def call(*args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            spent[step] += time.perf_counter() - start
    return call


class _Timed:
    """``obj`` whose method ``method`` adds its time to ``spent[step]``."""

    def __init__(self, obj, method: str, step: str, spent: dict):
        setattr(self, method, _timed(getattr(obj, method), step, spent))


def _figures(samples: list[float]) -> dict[str, float]:
    a = np.asarray(samples) * 1000.0
    return {"median_ms": round(float(np.median(a)), 2), "p90_ms": round(float(np.percentile(a, 90)), 2)}


def run(frames: int = 50, weights: str | Path | None = None, fold: bool = True, channels_last: bool = True,
        num_threads: int | None = None, seed: int = 0, source: str = "auto", mode: str | None = "click",
        detector_weights: str | Path | None = None, world: str = "plain") -> dict:
    """Median and p90 ms per step over ``frames`` frames, plus totals and what was measured.

    source: "auto" (simulation if available, else synthetic), "sim" or "synthetic".
    mode: "click" (point-prompt segmentation), "category" (category mode's target: detector, box prompt, shapes) or None
    (ground-truth mask, no target selection).
    world: the simulated frames' world, "plain" (the default scene) or "randomised" (see ``_sim_frames``).
    """
    import torch

    from perception.correction import CorrectionParams, correct_grasp
    from perception.errors import PerceptionError
    from perception.grasp_net import GraspNetwork
    from perception.lift import lift_grasp, pixels_for_distance
    from perception.postprocess import maps_to_camera, postprocess_net_output
    from perception.preprocess import preprocess
    from perception.category import find_target
    from perception.segmentation import PointPrompt, segment, segment_objects
    from perception.selection import LONG_MASK_END_DISCOUNT, select_grasps

    if mode not in (None, *MODES):
        raise PerceptionError(PerceptionReason.BAD_PARAMETERS, f"bench mode {mode!r}: use click, category or None")
    if source not in ("auto", "sim", "synthetic"):
        raise PerceptionError(PerceptionReason.BAD_PARAMETERS, f"bench source {source!r}: use auto, sim or synthetic")
    if world not in WORLDS:
        raise PerceptionError(PerceptionReason.BAD_PARAMETERS, f"bench world {world!r}: use plain or randomised")
    if world == "randomised" and source == "synthetic":
        raise PerceptionError(PerceptionReason.BAD_PARAMETERS, "the randomised world needs the simulation: use source='sim'")
    try:
        net = GraspNetwork.load(weights, num_threads=num_threads, fold=fold, channels_last=channels_last)
        weights_note = net.source
    except PerceptionError as exc:
        if exc.reason != PerceptionReason.MISSING_WEIGHTS:
            raise
        net = GraspNetwork.untrained(16, seed=seed, num_threads=num_threads, fold=fold, channels_last=channels_last)
        weights_note = f"random init, latency only: {exc}"
    detector = shapes = None
    if mode == "category":
        from perception.detector import Detector
        from perception.shape import ShapeClassifier

        detector, shapes = Detector.load(detector_weights), ShapeClassifier.load()

    scenes = None if source == "synthetic" else _sim_frames(frames, seed, world, named_only=mode == "category")
    if scenes is None:
        if source == "sim" or world == "randomised":
            raise PerceptionError(PerceptionReason.NO_SIMULATION, "hardware.sim is not available: use source='synthetic'")
        scenes = []
        for i in range(frames):
            frame, mask = synthetic_box_scene(seed + i)
            rows, cols = np.nonzero(mask)
            scenes.append((frame, mask, (int(np.median(cols)), int(np.median(rows))), "box"))
        scene_note = "synthetic box on a table" + (" (hardware.sim not available)" if source == "auto" else "")
    elif world == "plain":
        scene_note = "hardware.sim SimWorkcell default scene, target cycling over its objects"
    else:
        from hardware.sim import SCENE_NAMES  # there are scenes: the simulation imported

        scene_note = (f"randomised world, scenes {'/'.join(SCENE_NAMES)} in turn from seed "
                      f"{RANDOMISED_BENCH_SEED + seed * 100}, every object in view a target"
                      + (" (not the distractors no category names)" if mode == "category" else ""))
    scene_note += {None: ", ground-truth mask", "click": ", point prompt inside the target",
                   "category": ", detector box of the target's category"}[mode]

    def one_frame(frame: RGBDFrame, gt_mask: np.ndarray, click, category: str) -> dict[str, float]:
        stamps = {"start": time.perf_counter()}
        crop = net.default_crop(frame)
        x = preprocess(frame.rgb, frame.depth, crop)
        stamps["preprocess"] = time.perf_counter()
        raw = net.infer(x)
        stamps["network"] = time.perf_counter()
        maps = maps_to_camera(postprocess_net_output(raw, net.postprocess_params), crop)
        stamps["postprocess"] = time.perf_counter()
        mask = gt_mask
        if mode == "category":
            spent = {"detection": 0.0, "segmentation": 0.0, "shapes": 0.0}
            searched = time.perf_counter()
            mask = find_target(frame, category, _Timed(detector, "find", "detection", spent), _timed(segment, "segmentation", spent),
                               _timed(segment_objects, "segmentation", spent),
                               _Timed(shapes, "probabilities", "shapes", spent)).mask.mask
            # The search's own work between those calls (its masks' pairs and pieces, their scores) is the search's.
            spent["shapes"] += time.perf_counter() - searched - sum(spent.values())
            # find_target's steps interleave: each gets the time spent in it, in STEPS order.
            for step in ("detection", "segmentation", "shapes"):
                stamps[step] = stamps[list(stamps)[-1]] + spent[step]
        elif mode == "click":
            mask = segment(frame, PointPrompt(*click)).mask
            stamps["segmentation"] = time.perf_counter()
        grasps = select_grasps(maps, mask, k=5, end_discount=LONG_MASK_END_DISCOUNT)  # as SelectTarget
        stamps["selection"] = time.perf_counter()
        params = CorrectionParams(max_width_px=pixels_for_distance(frame, grasps[0].center, 0.12, mask))
        result = correct_grasp(grasps[0], mask, params)
        stamps["correction"] = time.perf_counter()
        lift_grasp(result.grasp, frame, mask)
        stamps["lift"] = time.perf_counter()
        names = list(stamps)
        return {name: stamps[name] - stamps[prev] for prev, name in zip(names, names[1:])}

    one_frame(*scenes[0])  # warm-up: one-off allocations and thread start-up are not per-frame latency
    times: dict[str, list[float]] = {k: [] for k in (*STEPS, "total", "network_selection_correction")}
    failures: dict[str, int] = {}
    for scene in scenes:
        try:
            steps = one_frame(*scene)
        except PerceptionError as exc:  # e.g. the detector missed the category in this frame: not a latency sample
            failures[exc.reason] = failures.get(exc.reason, 0) + 1
            continue
        for name, dt in steps.items():
            times[name].append(dt)
        times["total"].append(sum(steps.values()))
        times["network_selection_correction"].append(steps["network"] + steps["selection"] + steps["correction"])
    return {
        "frames": len(times["total"]),
        "mode": mode,
        "scene": scene_note,
        "weights": weights_note,
        "fold_batchnorm": fold,
        "channels_last": channels_last,
        "threads": torch.get_num_threads(),
        "failed_frames": failures,
        **{name: _figures(samples) for name, samples in times.items() if samples},
    }

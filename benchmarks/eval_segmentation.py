"""Evaluate promptable segmentation on held-out rendered scenes.

For every scene type (single, cluttered, stacked) and seed, the simulated workcell renders one
camera frame; each object with enough visible pixels is prompted twice: a point prompt at its
most interior visible pixel (where a user clicks) and a box prompt of its visible pixels'
bounding box with each side moved by up to 5% of the box size, like a detector's box. Reported per
(scene type, prompt type): mean and minimum mask IoU against the renderer's ground truth (a
PerceptionError counts as IoU 0), median / p90 wall-clock latency of ``Segmenter.segment`` and its
median thread CPU time (OpenCV runs on one thread here, so that figure holds all the work; on a
shared, loaded machine the wall clock runs above it).

The default seeds (2000...) are held out: the tests use seeds below 100; tuning used 200-214,
1000-1039 and 3000-3039. ``--world randomised`` shows each scene in the randomised world of its seed
(shape variants, random colours and textures, table, light, camera pose, stereo depth faults).

    .venv/bin/python benchmarks/eval_segmentation.py [--seeds 2000-2019] [--world randomised] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import sys
import time

import cv2
import numpy as np

from hardware.errors import SceneError
from perception.errors import PerceptionError
from perception.segmentation import BoxPrompt, PointPrompt, Segmenter

SCENES = ("single", "cluttered", "stacked")
PROMPTS = ("point", "box")
MIN_VISIBLE_PIXELS = 150  # objects hidden almost entirely are not fair prompts
BOX_JITTER = 0.05  # fraction of the box size each side may move, like a detector's box


def prompts_for(ids: np.ndarray, obj_id: int, rng: np.random.Generator):
    """The point prompt (most interior visible pixel) and a jittered box prompt for one object."""
    visible = (ids == obj_id).astype(np.uint8)
    distance = cv2.distanceTransform(np.pad(visible, 1), cv2.DIST_L2, 3)[1:-1, 1:-1]
    v, u = np.unravel_index(int(np.argmax(distance)), distance.shape)
    point = PointPrompt(float(u), float(v))
    vv, uu = np.nonzero(visible)
    u0, v0, u1, v1 = uu.min(), vv.min(), uu.max() + 1.0, vv.max() + 1.0
    du, dv = BOX_JITTER * (u1 - u0), BOX_JITTER * (v1 - v0)
    j = rng.uniform(-1, 1, 4) * (du, dv, du, dv)
    h, w = ids.shape
    box = BoxPrompt(
        float(np.clip(u0 + j[0], 0, w - 1)), float(np.clip(v0 + j[1], 0, h - 1)),
        float(np.clip(u1 + j[2], u0 + j[0] + 2, w)), float(np.clip(v1 + j[3], v0 + j[1] + 2, h)),
    )
    return {"point": point, "box": box}


def evaluate(seeds: list[int], scenes=SCENES, segmenter: Segmenter | None = None, repeats: int = 3,
             world: str = "plain") -> dict:
    """Per (scene, prompt): mean IoU, min IoU, latency median/p90 in ms, number of prompts, failures
    (PerceptionError, counted as IoU 0), scenes rendered (seeds without a stable arrangement are skipped)."""
    from hardware.sim import SimWorkcell  # pybullet starts only when scenes are rendered
    from hardware.sim.randomised import world_scene

    segmenter = segmenter or Segmenter()
    results = {}
    for scene in scenes:
        ious = {k: [] for k in PROMPTS}
        times = {k: [] for k in PROMPTS}
        cpu_times = {k: [] for k in PROMPTS}
        failures = {k: 0 for k in PROMPTS}
        skipped = 0
        for seed in seeds:
            rng = np.random.default_rng(seed)
            try:
                spec, variation = world_scene(world, scene, seed)
                with SimWorkcell(scene=spec, seed=seed, depth_noise=True, variation=variation) as cell:
                    frame = cell.robot.camera.capture()
                    ids = cell.segmentation()
                    object_ids = [o.id for o in cell.objects]
            except SceneError:  # the scene generator found no stable arrangement for this seed
                skipped += 1
                continue
            for obj_id in object_ids:
                truth = ids == obj_id
                if np.count_nonzero(truth) < MIN_VISIBLE_PIXELS:
                    continue
                for kind, prompt in prompts_for(ids, obj_id, rng).items():
                    mask = None
                    for _ in range(repeats):
                        t, c = time.perf_counter(), time.thread_time()
                        try:
                            mask = segmenter.segment(frame, prompt).mask
                        except PerceptionError:
                            mask = None
                        cpu_times[kind].append(time.thread_time() - c)
                        times[kind].append(time.perf_counter() - t)
                    if mask is None:
                        failures[kind] += 1
                        ious[kind].append(0.0)
                        continue
                    ious[kind].append(np.count_nonzero(mask & truth) / np.count_nonzero(mask | truth))
        for kind in PROMPTS:
            t_ms = np.array(times[kind]) * 1e3
            cpu_ms = np.array(cpu_times[kind]) * 1e3
            results[f"{scene}/{kind}"] = {
                "mean_iou": float(np.mean(ious[kind])) if ious[kind] else float("nan"),
                "min_iou": float(np.min(ious[kind])) if ious[kind] else float("nan"),
                "median_ms": float(np.median(t_ms)) if t_ms.size else float("nan"),
                "p90_ms": float(np.percentile(t_ms, 90)) if t_ms.size else float("nan"),
                "cpu_median_ms": float(np.median(cpu_ms)) if cpu_ms.size else float("nan"),
                "prompts": len(ious[kind]),
                "failures": failures[kind],
                "scenes": len(seeds) - skipped,
            }
    return results


def parse_seeds(text: str) -> list[int]:
    if "-" in text:
        first, last = (int(x) for x in text.split("-"))
        return list(range(first, last + 1))
    return [int(x) for x in text.split(",")]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="2000-2019", help="held-out scene seeds: 'first-last' or 'a,b,c'")
    parser.add_argument("--scenes", nargs="+", default=list(SCENES), choices=SCENES)
    parser.add_argument("--repeats", type=int, default=3, help="timed runs per prompt")
    parser.add_argument("--world", choices=("plain", "randomised"), default="plain",
                        help="randomised: every scene in the randomised world of its seed (hardware/sim/randomised.py)")
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args(argv)
    # One OpenCV thread: the thread CPU time then covers all the work, and a shared machine's load
    # (which inflates wall-clock times) shows as the gap between the two.
    cv2.setNumThreads(1)
    results = evaluate(parse_seeds(args.seeds), args.scenes, repeats=args.repeats, world=args.world)
    header = f"{'scene':<10} {'prompt':<6} {'mean IoU':>8} {'min IoU':>8} {'median ms':>10} {'p90 ms':>8} {'cpu ms':>7}"
    print(header + f" {'prompts':>8} {'failed':>7} {'scenes':>7}")
    for key, r in results.items():
        scene, kind = key.split("/")
        print(
            f"{scene:<10} {kind:<6} {r['mean_iou']:>8.3f} {r['min_iou']:>8.3f} {r['median_ms']:>10.2f} {r['p90_ms']:>8.2f}"
            f" {r['cpu_median_ms']:>7.2f}"
            f" {r['prompts']:>8d} {r['failures']:>7d} {r['scenes']:>7d}"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"seeds": args.seeds, "results": results}, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())

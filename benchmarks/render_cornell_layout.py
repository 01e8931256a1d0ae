"""Render a Cornell-layout grasp set from the simulation: objects the grasp network never saw, another camera.

The shipped grasp network was trained on the workcell's own camera (0.75 m above the table, 45 degree
field of view: 773 px per metre on the table). This set is seen as the Cornell data set was, by a Kinect
at about 0.6 m (f = 525 px, 640x480: 875 px per metre, objects 13 % larger in pixels), one object per
image, and written in Cornell's layout so that ``executive evaluate-grasps --dataset cornell:DIR`` reads
it as it reads Cornell (with Cornell's nominal intrinsics and no camera pose):

    pcdNNNNr.png     RGB
    pcdNNNNd.tiff    depth in metres as the simulated sensor measured it (noise and holes on)
    pcdNNNNcpos.txt  positive rectangles, 4 "x y" corner lines each, edge 0->1 along the grasp axis

Objects: the grasp network's held-out categories (dinosaur, mango) and the household families of
``hardware.sim.objects.FAMILIES``, in turn; neither was in its training data. Each image's target is
labelled by the training data's analytic antipodal test (``perception.training.grasp_data``), and at
most ``--rectangles`` of its labels are kept (seeded), about as many as a Cornell image has; ``--rectangles
0`` keeps them all (Jacquard's convention: every grasp that holds is a label). A seed
whose target gets no label (a flat object the fingers cannot reach under) moves on to the next one.
No pybullet_data model but ``random_urdfs`` is used (those are kept for independent checks).

    .venv/bin/python benchmarks/render_cornell_layout.py --out /tmp/cornell_sim [--images 45] [--seed 0] [--rectangles 8] [--ray local]
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import cv2
import numpy as np

from executive import arguments
from hardware.errors import SceneError
from hardware.sim import FAMILIES, build_scene_spec
from hardware.sim.randomised import CameraPose
from perception.metric import GraspRectangle
from perception.training.grasp_data import LabelParams, label_frame, render_scene

KINDS = ("dinosaur", "mango") + FAMILIES
KINECT_FOCAL_PX, HEIGHT_M, IMAGE_HEIGHT_PX = 525.0, 0.6, 480
SEED_STRIDE = 10_000  # seeds of one kind: seed * 1_000_003 + kind * SEED_STRIDE + k


def kinect_pose() -> CameraPose:
    """The Kinect-like camera: straight down from HEIGHT_M above the workcell camera's target."""
    from hardware.robot_description import load_description

    cfg = load_description().config["camera"]
    x, y, z = (float(v) for v in cfg["look_at"])
    fov = math.degrees(2 * math.atan(IMAGE_HEIGHT_PX / 2 / KINECT_FOCAL_PX))
    return CameraPose(position=(x, y, z + HEIGHT_M), look_at=(x, y, z), up=tuple(cfg["up"]), vertical_fov_deg=fov)


def render_image(kind: str, seed: int, rectangles: int, camera: CameraPose) -> tuple[np.ndarray, np.ndarray, list[GraspRectangle]] | None:
    """(rgb, depth, rectangles of the target) of one scene, or None when its target gets no label."""
    spec = build_scene_spec("single", seed, category=kind)
    frame, segmentation, objects, lowest = render_scene(spec, seed, pose=camera)
    target = spec.target if spec.target is not None else 0
    rng = np.random.default_rng([seed, 5])
    _, labels = label_frame(frame, segmentation, objects[target : target + 1], lowest[target : target + 1], [True],
                            LabelParams(), rng)
    grasps = labels[0].grasps
    if not grasps:
        return None
    chosen = rng.choice(len(grasps), size=min(rectangles or len(grasps), len(grasps)), replace=False)
    rects = [GraspRectangle.from_center((grasps[i].u, grasps[i].v), grasps[i].angle, grasps[i].opening_px, grasps[i].jaw_px)
             for i in sorted(chosen)]
    return frame.rgb, frame.depth, rects


def render_set(out: Path, images: int, seed: int, rectangles: int, log=print, shard: tuple[int, int] = (0, 1)) -> int:
    """Write ``images`` images (image w shows ``KINDS[w % len(KINDS)]``); returns how many this call wrote.

    A kind's images depend only on its own seeds, so ``shard=(i, n)`` (the kinds k with k % n == i) writes
    exactly the files one process would: n shards side by side (``--ray``) write the whole set.
    """
    out.mkdir(parents=True, exist_ok=True)
    camera, written = kinect_pose(), 0
    for k in range(shard[0], len(KINDS), shard[1]):
        kind, tried = KINDS[k], 0
        for w in range(k, images, len(KINDS)):
            while True:
                scene_seed = seed * 1_000_003 + k * SEED_STRIDE + tried
                tried += 1
                try:
                    result = render_image(kind, scene_seed, rectangles, camera)
                except SceneError:
                    continue
                if result is not None:
                    break
                if tried > 20 * (w // len(KINDS) + 1):
                    raise SystemExit(f"{kind}: no labelled target in {tried} seeds; leave it out")
            rgb, depth, rects = result
            stem = out / f"pcd{w:04d}"
            cv2.imwrite(f"{stem}r.png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
            cv2.imwrite(f"{stem}d.tiff", depth.astype(np.float32))
            Path(f"{stem}cpos.txt").write_text("".join(f"{u:.2f} {v:.2f}\n" for r in rects for u, v in r.points))
            written += 1
            log(f"image {w}: {kind} seed {scene_seed}, {len(rects)} rectangles")
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="folder to write (outside git)")
    parser.add_argument("--images", type=int, default=45)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rectangles", type=arguments.integer(0, 10**6), default=8,
                        help="labels kept per image (default 8; 0: every label)")
    parser.add_argument("--ray", metavar="ADDRESS", help="render the kinds as tasks on a Ray cluster (docs/cluster.md); "
                                                         "--out must be a folder every node shares")
    args = parser.parse_args(argv)
    if args.ray:
        from executive.cluster import render_shards

        render_shards(args.ray, render_set, args.out.resolve(), args.images, args.seed, args.rectangles,
                      most=len(KINDS))
    else:
        render_set(args.out, args.images, args.seed, args.rectangles)
    return 0


if __name__ == "__main__":
    sys.exit(main())

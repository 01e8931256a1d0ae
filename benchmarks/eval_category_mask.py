"""Which object category mode segments: the detector's box alone, or the box with its cells' votes.

For every scene type and seed, a scene is drawn for one category (``CATEGORIES[seed % 10]``; in a stacked
scene an object of it lies on another), the simulated workcell renders one camera frame (depth noise on, as
in the cycle), and the shipped detector is asked for that category (``Detector.find``). Its box is given to
the segmenter twice: as it is, where the object that fits the box best is taken, and with the cells' votes
(``BoxPrompt.votes``), where of the objects that fit in it the one they vote for is taken. A mask is *right*
when its IoU with an object of the category (renderer ground truth) is at least 0.5. Reported per scene
type: scenes, found (the detector returned a box), right without and with the votes, and the scenes where
the votes changed the mask from right to wrong and from wrong to right.

The default seeds (6000...) are held out from the detector's training (0...1001, 300000...300999), the tests and the
grasping evaluation (its scene seeds are 0...209049).

    /work/venv/bin/python benchmarks/eval_category_mask.py [--seeds 6000-6099] [--scenes stacked ...] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from eval_segmentation import parse_seeds  # this folder is on sys.path when a benchmark runs as a script
from hardware.errors import SceneError
from perception.detector import CATEGORIES, Detector
from perception.errors import PerceptionError
from perception.segmentation import BoxPrompt, Segmenter

SCENES = ("single", "cluttered", "stacked")


def _right(segmenter: Segmenter, frame, prompt: BoxPrompt, truths: list[np.ndarray]) -> bool:
    try:
        mask = segmenter.segment(frame, prompt).mask
    except PerceptionError:
        return False
    return bool(max(np.count_nonzero(mask & t) / max(1, np.count_nonzero(mask | t)) for t in truths) >= 0.5)


def evaluate(seeds: list[int], scenes=SCENES, detector: Detector | None = None) -> dict:
    """Per scene type: scenes, found, right_box, right_votes, lost (right -> wrong), gained (wrong -> right)."""
    from hardware.sim import SimWorkcell, build_scene_spec  # pybullet starts only when scenes are rendered

    detector = detector or Detector.load()
    segmenter = Segmenter()
    results = {}
    for scene in scenes:
        counts = dict.fromkeys(("scenes", "found", "right_box", "right_votes", "lost", "gained"), 0)
        for seed in seeds:
            category = CATEGORIES[seed % len(CATEGORIES)]
            try:
                spec = build_scene_spec(scene, seed, category=category)
                with SimWorkcell(scene=spec, seed=seed, depth_noise=True) as cell:
                    frame = cell.robot.camera.capture()
                    ids = cell.segmentation()
                    truths = [ids == o.id for o in cell.objects if o.category == category]
            except SceneError:  # the scene generator found no stable arrangement for this seed
                continue
            counts["scenes"] += 1
            try:
                found = detector.find(frame, category)
            except PerceptionError:
                continue
            counts["found"] += 1
            box = _right(segmenter, frame, BoxPrompt(*found.box), truths)
            votes = _right(segmenter, frame, BoxPrompt(*found.box, votes=found.votes), truths)
            counts["right_box"] += box
            counts["right_votes"] += votes
            counts["lost"] += box and not votes
            counts["gained"] += votes and not box
        results[scene] = counts
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="6000-6099", help="inclusive range, e.g. 6000-6099")
    parser.add_argument("--scenes", nargs="+", default=list(SCENES), choices=SCENES)
    parser.add_argument("--json", help="also write the counts to this file")
    args = parser.parse_args(argv)
    results = evaluate(parse_seeds(args.seeds), scenes=tuple(args.scenes))
    print(f"{'scene':<10} {'scenes':>6} {'found':>6} {'right: box':>11} {'box + votes':>12} {'lost':>5} {'gained':>7}")
    for scene, c in results.items():
        print(f"{scene:<10} {c['scenes']:>6} {c['found']:>6} {c['right_box']:>11} {c['right_votes']:>12} "
              f"{c['lost']:>5} {c['gained']:>7}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

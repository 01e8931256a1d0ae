"""How category mode finds its target: the detector's confident boxes, and the search below them.

For every scene type and seed, the simulated workcell renders one camera frame and the shipped
detector is asked for every category (``Detector.find``). A category in the scene (an object of it
with at least 150 visible pixels) counts as *detected* when a detection above the detection threshold
overlaps one of its objects (box IoU >= 0.5), *searched* when only the search below that threshold
(down to ``Detector.search_threshold``) finds such a box, *wrong* when the box returned overlaps none
of its objects, *missed* when nothing is returned. A category not in the scene counts a *false alarm*
when anything is returned for it, split by whether the detection or only the search returned it.

The default seeds (5000...) are held out from the detector's training (0...1001, 300000...300999,
700000...700899, 800000...800299) and the tests. ``--world randomised`` shows every scene in the
randomised world of its seed (shape variants, random colours and textures, table, light, camera pose); ``--weights``
measures other detector weights than the shipped ones.

    .venv/bin/python benchmarks/eval_category_search.py [--seeds 5000-5099] [--world randomised] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from eval_segmentation import parse_seeds  # this folder is on sys.path when a benchmark runs as a script
from hardware.errors import SceneError
from perception.detector import CATEGORIES, Detector, box_iou, find_category
from perception.errors import PerceptionError

SCENES = ("single", "cluttered", "stacked")
MIN_VISIBLE_PIXELS = 150


def evaluate(seeds: list[int], scenes=SCENES, detector: Detector | None = None, world: str = "plain") -> dict:
    """Per scene type: counts of detected / searched / wrong / missed present categories and of false alarms."""
    from hardware.sim import SimWorkcell  # pybullet starts only when scenes are rendered
    from hardware.sim.randomised import world_scene

    detector = detector or Detector.load()
    results = {}
    for scene in scenes:
        counts = dict.fromkeys(("detected", "searched", "wrong", "missed", "absent", "false_alarm_detected",
                                "false_alarm_searched", "scenes"), 0)
        for seed in seeds:
            try:
                spec, variation = world_scene(world, scene, seed)
                with SimWorkcell(scene=spec, seed=seed, depth_noise=False, variation=variation) as cell:
                    frame = cell.robot.camera.capture()
                    boxes = {}
                    for obj in cell.objects:
                        pixels = cell.visible_pixels(obj)
                        if obj.category in CATEGORIES and len(pixels) >= MIN_VISIBLE_PIXELS:
                            boxes.setdefault(obj.category, []).append((*pixels.min(axis=0), *(pixels.max(axis=0) + 1)))
            except SceneError:  # the scene generator found no stable arrangement for this seed
                continue
            counts["scenes"] += 1
            detections = detector.detect(frame)
            for category in CATEGORIES:
                try:
                    found = detector.find(frame, category)
                except PerceptionError:
                    found = None
                try:
                    confident = find_category(detections, category) == found
                except PerceptionError:
                    confident = False
                if category not in boxes:
                    counts["absent"] += 1
                    if found is not None:
                        counts["false_alarm_detected" if confident else "false_alarm_searched"] += 1
                elif found is None:
                    counts["missed"] += 1
                elif box_iou(np.array([found.box]), np.array(boxes[category], dtype=float)).max() < 0.5:
                    counts["wrong"] += 1
                else:
                    counts["detected" if confident else "searched"] += 1
        results[scene] = counts
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="5000-5099", help="inclusive range, e.g. 5000-5099")
    parser.add_argument("--world", choices=("plain", "randomised"), default="plain")
    parser.add_argument("--scenes", nargs="+", choices=SCENES, default=SCENES)
    parser.add_argument("--weights", help="detector weights (default: the shipped ones)")
    parser.add_argument("--json", help="also write the counts to this file")
    args = parser.parse_args(argv)
    detector = Detector.load(args.weights)
    results = evaluate(parse_seeds(args.seeds), scenes=tuple(args.scenes), detector=detector, world=args.world)
    print(f"detection threshold {detector.conf_threshold}, search threshold {detector.search_threshold}")
    print(f"{'scene':<10} {'present':>7} {'detected':>9} {'searched':>9} {'wrong':>6} {'missed':>7} "
          f"{'absent':>7} {'false alarms (detected + searched)':>36}")
    for scene, c in results.items():
        present = c["detected"] + c["searched"] + c["wrong"] + c["missed"]
        alarms = c["false_alarm_detected"] + c["false_alarm_searched"]
        print(f"{scene:<10} {present:>7} {c['detected']:>9} {c['searched']:>9} {c['wrong']:>6} {c['missed']:>7} "
              f"{c['absent']:>7} {alarms:>5} ({100 * alarms / max(c['absent'], 1):.1f} %: "
              f"{c['false_alarm_detected']} + {c['false_alarm_searched']})")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""How category mode finds its target: the detector's box where the shape classifier agrees, else the shape search.

For every scene type and seed, the simulated workcell renders one camera frame (the noisy sensor the
executive sees) and category mode's target is asked for every category (``perception.category.find_target``
with the shipped detector, segmenter and shape classifier). A category in the scene (an object of it with at
least 150 visible pixels) counts as *detected* when the target came from the detector's box and its mask's
box overlaps one of the category's objects (box IoU >= 0.5), *shaped* when the shape search found such an
object, *wrong* when the mask overlaps none of them, *missed* when nothing is returned. A category not in
the scene counts a *false alarm* when anything is returned for it, split by which of the two returned it.

The default seeds (5000...) are held out from the detector's and the shape classifier's training (0...1001,
300000...300999, 700000...700899, 800000...800299, 900000...902399), from the tests and from the tuning of
``perception.category``'s thresholds (seeds 6000-6029). ``--world randomised`` shows every scene in the
randomised world of its seed (shape variants, random colours and textures, table, light, camera pose);
``--weights`` / ``--shapes`` measure other weights than the shipped ones, ``--detector-only`` the detector's box
alone (no shape classifier).

    .venv/bin/python benchmarks/eval_category_search.py [--seeds 5000-5099] [--world randomised] [--json out.json]
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from eval_segmentation import parse_seeds  # this folder is on sys.path when a benchmark runs as a script
from hardware.errors import SceneError
from perception.category import find_target, mask_box
from perception.detector import CATEGORIES, Detector, box_iou
from perception.errors import PerceptionError
from perception.segmentation import segment, segment_objects
from perception.shape import ShapeClassifier

SCENES = ("single", "cluttered", "stacked")
MIN_VISIBLE_PIXELS = 150
COUNTS = ("detected", "shaped", "wrong", "missed", "absent", "false_alarm_detected", "false_alarm_shaped", "scenes")


def evaluate(seeds: list[int], scenes=SCENES, detector: Detector | None = None, shapes: ShapeClassifier | None = None,
             world: str = "plain") -> dict:
    """Per scene type: counts of detected / shaped / wrong / missed present categories and of false alarms."""
    from hardware.sim import SimWorkcell  # pybullet starts only when scenes are rendered
    from hardware.sim.randomised import world_scene

    detector = detector or Detector.load()
    results = {}
    for scene in scenes:
        counts = dict.fromkeys(COUNTS, 0)
        for seed in seeds:
            try:
                spec, variation = world_scene(world, scene, seed)
                with SimWorkcell(scene=spec, seed=seed, variation=variation) as cell:
                    frame = cell.robot.camera.capture()
                    boxes = {}
                    for obj in cell.objects:
                        pixels = cell.visible_pixels(obj)
                        if obj.category in CATEGORIES and len(pixels) >= MIN_VISIBLE_PIXELS:
                            boxes.setdefault(obj.category, []).append((*pixels.min(axis=0), *(pixels.max(axis=0) + 1)))
            except SceneError:  # the scene generator found no stable arrangement for this seed
                continue
            counts["scenes"] += 1
            for category in CATEGORIES:
                try:
                    target = find_target(frame, category, detector, segment, segment_objects, shapes)
                except PerceptionError:
                    target = None
                by = "detected" if target is not None and target.found_by == "detector" else "shaped"
                if category not in boxes:
                    counts["absent"] += 1
                    if target is not None:
                        counts[f"false_alarm_{by}"] += 1
                elif target is None:
                    counts["missed"] += 1
                elif box_iou(np.array([mask_box(target.mask.mask)]), np.array(boxes[category], dtype=float)).max() < 0.5:
                    counts["wrong"] += 1
                else:
                    counts[by] += 1
        results[scene] = counts
    return results


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="5000-5029", help="inclusive range, e.g. 5000-5099")
    parser.add_argument("--world", choices=("plain", "randomised"), default="plain")
    parser.add_argument("--scenes", nargs="+", choices=SCENES, default=SCENES)
    parser.add_argument("--weights", help="detector weights (default: the shipped ones)")
    parser.add_argument("--shapes", help="shape classifier weights (default: the shipped ones)")
    parser.add_argument("--detector-only", action="store_true", help="the detector's box alone, without the shape classifier")
    parser.add_argument("--json", help="also write the counts to this file")
    args = parser.parse_args(argv)
    detector = Detector.load(args.weights)
    shapes = None if args.detector_only else ShapeClassifier.load(args.shapes)
    results = evaluate(parse_seeds(args.seeds), scenes=tuple(args.scenes), detector=detector, shapes=shapes, world=args.world)
    print(f"detection threshold {detector.conf_threshold}, search threshold {detector.search_threshold}")
    print(f"{'scene':<10} {'present':>7} {'detected':>9} {'shaped':>9} {'wrong':>6} {'missed':>7} "
          f"{'absent':>7} {'false alarms (detected + shaped)':>34}")
    for scene, c in results.items():
        present = c["detected"] + c["shaped"] + c["wrong"] + c["missed"]
        alarms = c["false_alarm_detected"] + c["false_alarm_shaped"]
        print(f"{scene:<10} {present:>7} {c['detected']:>9} {c['shaped']:>9} {c['wrong']:>6} {c['missed']:>7} "
              f"{c['absent']:>7} {alarms:>5} ({100 * alarms / max(c['absent'], 1):.1f} %: "
              f"{c['false_alarm_detected']} + {c['false_alarm_shaped']})")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

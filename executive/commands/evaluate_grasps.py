"""``executive evaluate-grasps``: rectangle-metric accuracy on Cornell or Jacquard, before and after correction.

For every test image of the split: the network's maps on a 224 px crop
(Cornell: a square crop around the centre of the ground-truth rectangles, as
the GR-ConvNet evaluation does, of 224 px or, for weights that name their
training scale, of the size that shows the table at that scale, measured with
the nominal intrinsics below and the median depth; Jacquard: the whole 1024x1024 image resized to
224), the target mask, the best in-mask grasp argmax(Q * M) ("raw") and that
grasp after Algorithm 1 ("corrected"), each scored with the rectangle metric
against the image's ground truth. The network's own best peak without any
mask is reported too, for comparison with the published numbers.

Masks: Jacquard ships one per image (``*_mask.png``). Cornell has none; as the
seed paper made them with its segmenter from a prompt, they come from the
project's segmenter ``perception.segmentation.segment`` with a box prompt
around the union of the image's ground-truth rectangles. Cornell ships no
camera calibration, so the segmenter gets nominal Kinect v1 intrinsics
(f = 525 px, principal point at the image centre) and no camera pose (it then
fits the table plane to the depth). An image whose mask cannot be made counts
as a failure for both columns; images without a positive rectangle are skipped.
"""
from __future__ import annotations

import argparse
import json
import math
import sys

from executive import arguments

NAME = "evaluate-grasps"
HELP = "Rectangle-metric grasp accuracy on Cornell or Jacquard, raw and after geometry-based correction (Table 2)."

MARGIN_PX = {"cornell": 25.0, "jacquard": 5.0}  # the paper's delta for each dataset's annotations
KINECT_FOCAL_PX = 525.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--dataset", required=True, metavar="cornell:PATH|jacquard:PATH", help="dataset kind and folder")
    parser.add_argument("--weights", help="grasp network checkpoint (default: the shipped perception/weights/grasp_net.pt)")
    parser.add_argument("--split", choices=("image", "object", "all"), default="image",
                        help="evaluate the test images of an image-wise or object-wise 90/10 split, or every image "
                             "(a set no weights were trained on) (default image)")
    parser.add_argument("--limit", type=arguments.count, metavar="N", help="evaluate only the first N test images")
    parser.add_argument("--margin-px", type=arguments.number(0.0, 1000.0), help="correction margin delta in image pixels "
                                                        "(default 25 for Cornell, 5 for Jacquard, as the paper)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")


def _cornell_frame(sample):
    import numpy as np

    from hardware.types import RGBDFrame

    h, w = sample.depth.shape
    K = np.array([[KINECT_FOCAL_PX, 0, (w - 1) / 2], [0, KINECT_FOCAL_PX, (h - 1) / 2], [0, 0, 1]])
    return RGBDFrame(sample.rgb, sample.depth, K, np.eye(4), 0.0)


def _union_box(rectangles):
    import numpy as np

    points = np.vstack([r.points for r in rectangles])
    (u0, v0), (u1, v1) = points.min(axis=0), points.max(axis=0)
    return float(u0), float(v0), float(u1), float(v1)


def evaluate(dataset, indices, network, margin_px: float, progress=None) -> dict:
    """Counts and accuracies over ``indices`` of ``dataset`` (see the module docstring)."""
    import numpy as np

    from perception.correction import CorrectionParams, correct_grasp
    from perception.errors import PerceptionError
    from perception.metric import is_grasp_correct
    from perception.postprocess import grasps_from_maps
    from perception.preprocess import CropTransform
    from perception.selection import select_grasps

    cornell = dataset.kind == "Cornell"
    if cornell:
        from perception.segmentation import BoxPrompt, segment

    counts = {"images": 0, "raw": 0, "corrected": 0, "network_peak": 0, "corrections_applied": 0,
              "mask_failures": 0, "no_grasp_in_mask": 0, "no_ground_truth": 0}
    for n, i in enumerate(indices):
        if progress:
            progress(n + 1, len(indices))
        sample = dataset[i]
        if not sample.rectangles:
            counts["no_ground_truth"] += 1
            continue
        h, w = sample.depth.shape
        frame = _cornell_frame(sample) if cornell else None
        if cornell:
            centre = np.vstack([r.points for r in sample.rectangles]).mean(axis=0)
            size = network.crop_size(sample.depth, frame.K)
            crop = CropTransform.around((float(centre[0]), float(centre[1])), (h, w), size)
        else:
            crop = CropTransform.around(((w - 1) / 2, (h - 1) / 2), (h, w), min(h, w))
        maps = network.predict_arrays(sample.rgb, sample.depth, crop)
        counts["images"] += 1
        peaks = grasps_from_maps(maps, max_peaks=1)
        counts["network_peak"] += int(bool(peaks) and is_grasp_correct(peaks[0], sample.rectangles))
        try:
            target = segment(frame, BoxPrompt(*_union_box(sample.rectangles))) if cornell else sample.mask
        except PerceptionError:
            counts["mask_failures"] += 1
            continue
        try:
            raw = select_grasps(maps, target, k=1)[0]
        except PerceptionError:
            counts["no_grasp_in_mask"] += 1
            continue
        result = correct_grasp(raw, target, CorrectionParams(margin_px=margin_px, max_width_px=float(crop.size)))
        counts["corrections_applied"] += int(result.corrected)
        counts["raw"] += int(is_grasp_correct(raw, sample.rectangles))
        counts["corrected"] += int(is_grasp_correct(result.grasp, sample.rectangles))
    total = max(counts["images"], 1)
    return {**counts, **{f"accuracy_{k}": counts[k] / total for k in ("raw", "corrected", "network_peak")}}


def _percent(x: float) -> str:
    return f"{100 * x:.1f}%" if math.isfinite(x) else "-"


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from executive.errors import UserError
    from perception.training.datasets import open_dataset, split_indices
    from perception.errors import PerceptionError
    from perception.grasp_net import GraspNetwork

    if args.limit is not None and args.limit < 1:
        raise UserError(f"--limit {args.limit}: give at least 1 image")
    try:
        dataset = open_dataset(args.dataset)
        test = list(range(len(dataset))) if args.split == "all" else split_indices(dataset, args.split)[1]
        network = GraspNetwork.load(args.weights)
        if dataset.kind == "Cornell":
            import perception.segmentation  # noqa: F401 - fail before the loop when the segmenter is missing
    except PerceptionError as exc:
        raise UserError(str(exc)) from exc
    except ImportError as exc:
        raise UserError(f"Cornell masks need the project segmenter perception.segmentation: {exc}") from exc
    if args.limit:
        test = test[: args.limit]
    kind = dataset.kind.lower()
    margin = MARGIN_PX[kind] if args.margin_px is None else args.margin_px

    def progress(done: int, total: int) -> None:
        if not args.json and sys.stderr.isatty():
            print(f"\r{done}/{total} images", end="", file=sys.stderr, flush=True)

    try:
        figures = evaluate(dataset, test, network, margin, progress)
    except PerceptionError as exc:
        raise UserError(str(exc)) from exc
    if not args.json and sys.stderr.isatty():
        print(file=sys.stderr)
    method = f"GR-ConvNet ch{network.channel_size} ({Path(network.source).name}) + mask-guided selection"
    masks = "segmenter, box prompt around the ground-truth rectangles" if kind == "cornell" else "dataset mask files"
    report = {
        "dataset": kind, "path": str(dataset.root), "split": args.split, "weights": network.source,
        "method": method, "mask_source": masks, "margin_px": margin, "images_evaluated": figures["images"],
        "accuracy_raw": figures["accuracy_raw"], "accuracy_corrected": figures["accuracy_corrected"],
        "accuracy_network_peak": figures["accuracy_network_peak"],
        **{k: figures[k] for k in ("corrections_applied", "mask_failures", "no_grasp_in_mask", "no_ground_truth")},
    }
    if args.json:
        print(json.dumps(report))
        return 0
    rows = [(method, _percent(report["accuracy_raw"]), _percent(report["accuracy_corrected"]), str(figures["images"])),
            (f"GR-ConvNet ch{network.channel_size} best peak, no mask", _percent(report["accuracy_network_peak"]), "-",
             str(figures["images"]))]
    header = ("method", "accuracy raw", "accuracy corrected", "images evaluated")
    widths = [max(len(r[c]) for r in [header, *rows]) for c in range(4)]
    images = "every image" if args.split == "all" else f"{args.split}-wise test split"
    print(f"{kind} ({images}, {dataset.root}); masks: {masks}; margin {margin:g} px")
    for row in [header, *rows]:
        print("  ".join(cell.ljust(width) for cell, width in zip(row, widths)).rstrip())
    failures = {k: report[k] for k in ("mask_failures", "no_grasp_in_mask") if report[k]}
    if failures:
        print("counted as failures: " + ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in failures.items()))
    if report["no_ground_truth"]:
        print(f"skipped (no positive rectangle): {report['no_ground_truth']} images")
    return 0

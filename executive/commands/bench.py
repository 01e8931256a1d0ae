"""``executive bench``: latency per module and peak memory, in the shape of the paper's Table 8.

Sections: ``perception`` (every per-frame step, click and/or category mode,
on frames of the simulated workcell), ``plan`` (IK and trajectories for a full
pick and place, IK success over random top-down grasps), ``tick`` (the tree's
own overhead per tick, and instruction-to-first-motion latency), ``sim`` (scene
build, render and simulation speed), ``all`` (all four).
"""
from __future__ import annotations

import argparse
import json
import os
import resource

from executive import arguments

NAME = "bench"
HELP = "measure latency per module and peak memory (the paper's Table 8 shape)"
SECTIONS = ("perception", "plan", "tick", "sim", "all")

# The seed paper's Table 8 (per frame, whole pipeline): laptop RTX 3050 GPU and 8-core i7-9700 CPU.
PAPER = {
    "total_click": "67 ms GPU / 407 ms CPU",
    "total_category": "75 ms GPU / 499 ms CPU",
    "peak_memory": "2 GB GPU / 7.5 GB CPU",
}
TARGETS = {"total_click": 33.0, "total_category": 40.0, "peak_memory_mb": 1024.0}
PERCEPTION_ROWS = (
    ("preprocess", "grasp network: pre-processing"),
    ("network", "grasp network: forward pass"),
    ("postprocess", "grasp network: maps and peaks"),
    ("detection", "detection (category mode)"),
    ("segmentation", "segmentation"),
    ("shapes", "shape check and search (category mode)"),
    ("selection", "mask-guided grasp selection"),
    ("correction", "geometric correction"),
    ("lift", "lift to a base-frame pose"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("section", nargs="?", choices=SECTIONS, default="all", help="what to measure (default: all)")
    parser.add_argument("--mode", choices=("click", "category"), help="perception mode (default: both)")
    parser.add_argument("--frames", type=arguments.count, default=50, help="camera frames for perception (default: 50)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    from perception.bench import WORLDS

    parser.add_argument("--world", choices=WORLDS, default="plain",
                        help="the perception frames' world: plain (the default scene) or randomised (seeded scenes "
                             "of every type with random looks, camera and depth faults; default: plain)")
    parser.add_argument("--weights", help="grasp network weights (default: the shipped ones)")
    parser.add_argument("--detector-weights", help="detector weights (default: the shipped ones)")


def measure(section: str, modes: tuple[str, ...], frames: int, weights=None, detector_weights=None,
            world: str = "plain") -> dict:
    """Every figure of the chosen section(s), as one dict (ms as {"median_ms", "p90_ms"})."""
    figures: dict = {}
    if section in ("perception", "all"):
        from perception.bench import run as perception_run

        figures["perception"] = {mode: perception_run(frames=frames, weights=weights, mode=mode,
                                                      detector_weights=detector_weights, world=world)
                                  for mode in modes}
    if section in ("plan", "all"):
        from motion.bench import run as plan_run

        figures["plan"] = plan_run(plans=max(20, frames * 2), ik_poses=1000)
    if section in ("tick", "all"):
        from executive.bench_tick import run as tick_run

        figures["tick"] = tick_run(weights=weights)
    if section in ("sim", "all"):
        from hardware.sim.bench import run as sim_run

        figures["sim"] = sim_run()
    figures["peak_memory_mb"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, 1)
    figures["cpus"] = os.cpu_count()
    return figures


def _cell(figure: dict | None) -> str:
    if not figure:
        return f"{'-':>9} {'-':>9}"
    return f"{figure['median_ms']:>9.2f} {figure['p90_ms']:>9.2f}"


def format_table(figures: dict) -> str:
    lines = [f"{'module':<38} {'median ms':>9} {'p90 ms':>9}   paper / target"]
    for mode, perception in figures.get("perception", {}).items():
        failed = ", ".join(f"{n} {reason}" for reason, n in perception["failed_frames"].items())
        lines.append(f"-- perception, {mode} mode: {perception['frames']} frames, {perception['scene']}"
                     + (f"; not timed, no target: {failed}" if failed else ""))
        for key, label in PERCEPTION_ROWS:
            if key in perception:
                lines.append(f"{label:<38} {_cell(perception[key])}")
        total = f"total_{mode}"
        lines.append(f"{'total per frame (' + mode + ' mode)':<38} {_cell(perception['total'])}   "
                     f"{PAPER[total]}; target <= {TARGETS[total]:.0f} ms")
    if "plan" in figures:
        plan = figures["plan"]
        lines.append("-- motion")
        lines.append(f"{'IK + trajectories (full pick and place)':<38} {_cell(plan['plan'])}   target <= 5 ms")
        lines.append(f"{'grasp IK alone':<38} {_cell(plan['ik'])}   "
                     f"success {100 * plan['ik_success_rate']:.1f}% of {plan['ik']['n']} poses (target >= 99%)")
    if "tick" in figures:
        from executive.console import IDLE_FRAME_PERIOD_S

        tick = figures["tick"]
        lines.append("-- executive")
        lines.append(f"{'tree overhead per tick':<38} {_cell(tick['tick_overhead'])}   target <= 0.3 ms")
        lines.append(f"{'  the same, console attached':<38} {_cell(tick['tick_overhead_console'])}   target <= 0.3 ms")
        preview = tick["idle_preview"]
        lines.append(f"{'console preview while idle, moving':<38} {_cell(preview['moving'])}   "
                     f"between ticks, at most every {IDLE_FRAME_PERIOD_S:g} s, {preview['camera']}")
        lines.append(f"{'console preview while idle, still':<38} {_cell(preview['still'])}")
        lines.append(f"{'instruction to first arm motion':<38} {_cell(tick['instruction_to_first_motion'])}")
    if "sim" in figures:
        lines.append("-- simulation")
        for key, value in figures["sim"].items():
            if isinstance(value, dict) and "median_ms" in value:
                lines.append(f"{key:<38} {_cell(value)}")
            elif isinstance(value, dict) and "sim_s_per_wall_s" in value:
                lines.append(f"{key:<38} {value['sim_s_per_wall_s']:>9.1f}x real time, "
                             f"{value['objects']} objects, {value['step_ms']:.2f} ms per physics step")
    lines.append(f"{'peak resident memory':<38} {figures['peak_memory_mb']:>9.0f} MB   "
                 f"{PAPER['peak_memory']}; target <= 1 GB")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from executive.errors import UserError

    if args.frames < 2:
        raise UserError("--frames must be at least 2")
    modes = (args.mode,) if args.mode else ("click", "category")
    figures = measure(args.section, modes, args.frames, args.weights, args.detector_weights, args.world)
    print(json.dumps(figures) if args.json else format_table(figures))
    return 0

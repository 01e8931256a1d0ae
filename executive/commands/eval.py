"""``executive eval``: grasp success per category, scene and mode in simulation (the paper's Tables 5-7)."""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

from executive import arguments

NAME = "eval"
HELP = "evaluate grasp success in simulation per category, scene type and mode, raw vs corrected"
OBJECT_SETS = ("categories", "household", "shapes")  # hardware.sim.OBJECT_SETS' names: --help starts no pybullet


def _csv(choices):
    def parse(text: str) -> tuple[str, ...]:
        items = tuple(t.strip() for t in text.split(",") if t.strip())
        bad = [t for t in items if t not in choices]
        if bad or not items:
            raise argparse.ArgumentTypeError(f"expected a comma-separated list of {', '.join(choices)}, got {text!r}")
        return items
    return parse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from executive.evaluation import MODES, SCENE_TYPES

    parser.add_argument("--scenes", type=_csv(SCENE_TYPES), default=SCENE_TYPES, help="comma-separated (default: all)")
    parser.add_argument("--modes", type=_csv(MODES), default=MODES, help="comma-separated (default: click,category)")
    parser.add_argument("--objects", choices=OBJECT_SETS, default="categories",
                        help="categories: the paper's ten (click and category modes); household: mugs, bowls, open "
                             "boxes, balls, flat, tall and tool-like objects no detector knows; shapes: pybullet's "
                             "random_urdfs shapes the grasp network never trained on (click mode only for both) "
                             "(default: categories)")
    parser.add_argument("--categories", help="comma-separated subset of --objects (default: all of them)")
    parser.add_argument("--trials", type=arguments.count, default=50, help="trials per category, scene and mode (default: 50)")
    parser.add_argument("--seed", type=arguments.seed, default=0, help="evaluation seed (default: 0)")
    parser.add_argument("--world", choices=("plain", "randomised"), default="plain",
                        help="plain: the categories in their canonical shapes and own colours under the configured "
                             "camera; randomised: the same scene seeds with every object in a shape variant and random "
                             "colours, textures, light, camera pose and depth-sensor faults (hardware/sim/randomised.py) "
                             "(default: plain)")
    parser.add_argument("--tree", type=Path, help="tree of the corrected trials (default: trees/grasp_cycle.xml)")
    parser.add_argument("--raw-tree", type=Path,
                        help="tree of the raw trials (default: trees/grasp_cycle_no_correction.xml)")
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--no-correction", action="store_true", help="run only the raw (uncorrected) grasps")
    which.add_argument("--only-corrected", action="store_true",
                       help="run only the corrected grasps (raw trials never run the correction stage, so an "
                            "earlier run's raw results stay valid after a change to it)")
    parser.add_argument("--workers", type=arguments.threads,
                        help="parallel worker processes (default: 1); with --ray, Ray actors (default: one per CPU "
                             "of the cluster; with --ray local, also the local cluster's CPUs)")
    parser.add_argument("--ray", metavar="ADDRESS",
                        help="run the trials on Ray (pip install -e '.[cluster]'): local starts a cluster in this "
                             "process, auto connects to the running one (RAY_ADDRESS or `ray start` on this machine), "
                             "HOST:PORT or ray://HOST:10001 to another; the journal and results stay in --out here "
                             "(docs/cluster.md)")
    parser.add_argument("--weights", type=Path, help="grasp network weights (default: the shipped ones)")
    parser.add_argument("--detector-weights", type=Path, help="detector weights (default: the shipped ones)")
    parser.add_argument("--out", type=Path, default=Path("eval_out"), help="output folder (default: eval_out)")
    parser.add_argument("--resume", action="store_true",
                        help="keep the trials that OUT/trials.jsonl holds from an earlier run (interrupted, or of "
                             "fewer --trials or other --categories) and run only the others")


def run(args: argparse.Namespace) -> int:
    from executive.errors import UserError
    from executive.evaluation import (append_journal, failures, format_tables, progress_bar, read_journal,
                                      rewrite_journal, run_trials, summarise, trial_specs, write_outputs)
    from hardware.sim import OBJECT_SETS as KINDS

    known = KINDS[args.objects]
    categories = known
    if args.categories:
        categories = tuple(c.strip() for c in args.categories.split(","))
        unknown = [c for c in categories if c not in known]
        if unknown:
            raise UserError(f"unknown categories {', '.join(unknown)}: known with --objects {args.objects} are {', '.join(known)}")
    if args.objects != "categories" and "category" in args.modes:
        raise UserError(f"--objects {args.objects} is click mode only (no detector knows these objects): add --modes click")
    for option in ("tree", "raw_tree", "weights", "detector_weights"):
        path = getattr(args, option)
        if path is not None and not path.is_file():
            raise UserError(f"--{option.replace('_', '-')} {path}: no such file")
    if args.ray:
        from executive.cluster import import_ray

        import_ray()  # before the journal is touched: without Ray the run ends here, saying how to install it
    corrections = (False,) if args.no_correction else (True,) if args.only_corrected else (True, False)
    specs = trial_specs(args.scenes, args.modes, categories, args.trials, args.seed, corrections, args.world)
    # Every finished trial goes to the journal at once: an evaluation of hours keeps what it measured when
    # it is interrupted, and --resume runs only the rest (a trial is a pure function of its spec).
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UserError(f"--out {args.out}: cannot make the folder ({exc.strerror})") from None
    journal = args.out / "trials.jsonl"
    # Matched by TrialSpec.trial, so a larger run keeps a smaller one's trials.
    by_trial = {spec.trial: spec for spec in specs}
    kept, others = {}, []
    if args.resume:
        journalled, damaged = read_journal(journal)
        if damaged:
            print(f"resuming: skipped {damaged} damaged line(s) of {journal}", file=sys.stderr)
        for spec, result in journalled.items():
            mine = by_trial.get(spec.trial)
            if mine is not None:
                kept[mine] = replace(result, spec=mine)
            else:
                others.append(result)
    # The trials of a larger or other run stay in the journal: a smaller run resumed from it must not lose them.
    try:
        rewrite_journal(journal, [*others, *kept.values()])
    except OSError as exc:
        raise UserError(f"--out {args.out}: cannot write the journal {journal} ({exc.strerror})") from None
    if kept:
        print(f"resuming: {len(kept)} of {len(specs)} trials kept from {journal}", file=sys.stderr)

    def progress(done, total, result):
        append_journal(journal, result)
        progress_bar(done, total, result)

    started = time.time()
    todo = [spec for spec in specs if spec not in kept]
    workers = args.workers if args.ray else args.workers or 1
    new = run_trials(todo, workers, args.weights, args.detector_weights, args.tree, args.raw_tree,
                     progress=progress, ray_address=args.ray)
    results = sorted([*kept.values(), *new], key=lambda r: r.spec.index)
    table = summarise(results)
    meta = {
        "command": " ".join(["executive"] + sys.argv[1:]),
        "scenes": list(args.scenes), "modes": list(args.modes), "categories": list(categories),
        "trials": args.trials, "seed": args.seed, "world": args.world, "objects": args.objects, "workers": workers,
        "ray": args.ray,
        "corrections": list(corrections),
        "resumed_trials": len(kept),
        "wall_s": round(time.time() - started, 1), "date": time.strftime("%Y-%m-%d"),
        "machine": f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores".strip(),
    }
    paths = write_outputs(results, table, args.out, meta)
    print(format_tables(table))
    failed = failures(results)
    if failed:
        print(f"\nfailures ({len(failed)}):")
        print("\n".join(f"  {line}" for line in failed))
    print(f"\nwrote {', '.join(str(p) for p in paths)}")
    print(json.dumps({"trials": len(results), "successes": sum(r.success for r in results), "wall_s": meta["wall_s"]}))
    return 0

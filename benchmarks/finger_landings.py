"""How often a finger lands on the target before the gripper closes, and how such grasps hold.

Runs evaluation trials (``executive.evaluation.run_trial``, the shipped cycle and weights) and watches every
executed grasp: from the start of its pick until the gripper is told to close, after every physics step, the
summed normal force (N) of the contacts between the robot and the target. A grasp whose largest such force
reaches ``--force`` (5 N: the open fingers resting against the object while the arm settles stay far below)
counts as *landed*: a finger came down on the object, or pressed it aside, instead of passing it. Printed: per
outcome of the hold check (GraspVerify), how many grasps landed and how many did not; ``--json`` also writes
every grasp (largest force, the robot links in contact, where, the finger angles then).

    .venv/bin/python benchmarks/finger_landings.py --objects shapes --scenes cluttered --trials 50 --seed 0
    .venv/bin/python benchmarks/finger_landings.py --world randomised --scenes single cluttered stacked --trials 2

The default seed 0 is a development seed of the grasping evaluation (docs/results.md).
"""
from __future__ import annotations

import argparse
import json
import sys
from multiprocessing import Pool

import numpy as np
import pybullet

import executive.evaluation as evaluation
from executive import arguments
import executive.stack as stack_module


def _watched_trial(spec: evaluation.TrialSpec) -> dict:
    """One trial, with the largest pre-closing contact force of each grasp."""
    grasps: list[dict] = []
    current: dict = {}
    build = stack_module.build_sim_stack

    def watching_build(*args, **kwargs):
        stack = build(*args, **kwargs)
        sim = stack.sim
        target = evaluation.click_target(sim, spec.category)
        gripper = sim.robot.gripper
        close = gripper.close

        def closing(*a, **k):
            current["closed"] = True
            return close(*a, **k)

        gripper.close = closing

        def watch() -> None:
            if not current.get("picking") or current.get("closed"):
                return
            contacts = pybullet.getContactPoints(bodyA=sim.robot_id, bodyB=target.body_id, physicsClientId=sim.client)
            force = float(sum(c[9] for c in contacts))
            if force > current.get("force", 0.0):
                current.update(force=force, links=sorted({c[3] for c in contacts}),
                               points=[[round(x, 4) for x in c[5]] for c in contacts[:3]],
                               finger_angles=[round(float(a), 3) for a in gripper.finger_angles()])

        sim.world.add_controller(watch)

        def on_event(event: dict) -> None:
            if event.get("event") != "stage":
                return
            if event["stage"] == "Pick" and event["status"] == "running":
                current.clear()
                current["picking"] = True
            elif event["stage"] == "Pick":
                current["picking"] = False
            elif event["stage"] == "GraspVerify" and event["status"] != "running":
                grasps.append({"force": current.get("force", 0.0), "held": event["status"] == "success",
                               **{k: current.get(k) for k in ("links", "points", "finger_angles")}})

        stack.events.listeners.append(on_event)
        return stack

    stack_module.build_sim_stack = watching_build
    try:
        result = evaluation.run_trial(spec)
    finally:
        stack_module.build_sim_stack = build
    return {"scene": spec.scene, "category": spec.category, "scene_seed": spec.scene_seed,
            "success": result.success, "reason": result.reason, "grasps": grasps}


def _init() -> None:
    from executive.tree_loading import TREE_FILE, packaged_tree

    evaluation._init_worker(None, None, TREE_FILE, packaged_tree("grasp_cycle_no_correction.xml"))


def main(argv: list[str] | None = None) -> int:
    from hardware.sim import OBJECT_SETS, SCENE_NAMES

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--world", choices=("plain", "randomised"), default="plain")
    parser.add_argument("--objects", choices=tuple(OBJECT_SETS), default="categories")
    parser.add_argument("--scenes", nargs="+", choices=SCENE_NAMES, default=list(SCENE_NAMES))
    parser.add_argument("--trials", type=arguments.count, default=2, help="per scene type and category")
    parser.add_argument("--seed", type=arguments.seed, default=0)
    parser.add_argument("--force", type=arguments.number(0.0, 1000.0, low_inclusive=False), default=5.0, help="N: a grasp whose pre-closing contact reaches this landed")
    parser.add_argument("--workers", type=arguments.threads, default=2)
    parser.add_argument("--json", help="also write every trial's grasps to this file")
    args = parser.parse_args(argv)
    specs = evaluation.trial_specs(args.scenes, ["click"], list(OBJECT_SETS[args.objects]), args.trials, args.seed, (True,), args.world)
    with Pool(args.workers, initializer=_init) as pool:
        trials = pool.map(_watched_trial, specs)
    grasps = [g for t in trials for g in t["grasps"]]
    landed = [g for g in grasps if g["force"] >= args.force]
    passed = [g for g in grasps if g["force"] < args.force]
    print(f"{len(trials)} trials, {sum(t['success'] for t in trials)} succeeded; {len(grasps)} grasps checked")
    for name, group in (("landed", landed), ("passed", passed)):
        held = sum(g["held"] for g in group)
        print(f"  {name:<7} {len(group):>4} grasps ({100 * len(group) / max(len(grasps), 1):.0f} %), held {held} "
              f"({100 * held / max(len(group), 1):.0f} %), median force {np.median([g['force'] for g in group]) if group else 0:.1f} N")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(trials, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Speed and success figures of motion planning (``executive bench plan``).

``run()`` returns a dict: times in ms as {"median_ms", "p90_ms", "n"}; ``plan`` is
the wall time of one full pick-and-place plan from home (``plan_cpu`` the
same measured as this thread's CPU time, which other processes on a shared
machine do not inflate); ``ik`` one top-down grasp IK from home;
``ik_success_rate`` the fraction of random top-down grasp poses solved.

Poses are drawn uniformly over the workspace (jaco2.toml [workcell]
workspace_centre and workspace_size) with TCP heights from the clearance
margin to 6 cm and yaw in [-pi, pi): every one lies well inside the arm's
reach sphere and takes the standard top-down posture, so each should be solved.
"""
from __future__ import annotations

import time

import numpy as np

from hardware.robot_description import load_description
from motion.errors import PlanningError
from motion.kinematics import top_down_grasp
from motion.planning import PickAndPlacePlanner


def _figure(samples_s: list[float]) -> dict:
    ms = np.asarray(samples_s) * 1000.0
    return {"median_ms": float(np.median(ms)), "p90_ms": float(np.percentile(ms, 90)), "n": len(ms)}


def random_top_down_grasps(n: int, seed: int, clearance: float) -> list[np.ndarray]:
    """``n`` top-down grasp poses spread over the configured workspace (seeded)."""
    workcell = load_description().config["workcell"]
    centre = np.asarray(workcell["workspace_centre"], dtype=float)
    half = np.asarray(workcell["workspace_size"], dtype=float) / 2.0
    rng = np.random.default_rng(seed)
    xy = rng.uniform(centre - half, centre + half, size=(n, 2))
    z = rng.uniform(clearance, 0.06, size=n)
    yaw = rng.uniform(-np.pi, np.pi, size=n)
    return [top_down_grasp([x, y, h], a) for (x, y), h, a in zip(xy, z, yaw)]


def run(plans: int = 200, ik_poses: int = 1000, opening: float = 0.08, seed: int = 0) -> dict:
    """Time ``plans`` full plans and ``ik_poses`` grasp IK solves from home; count IK and plan successes."""
    planner = PickAndPlacePlanner()
    kin = planner.kinematics
    home = planner.home
    clearance = planner.config.clearance_margin
    planner.plan(home, top_down_grasp([0.0, -0.45, 0.03], 0.0), opening)  # warm caches before timing

    ik_times, ik_ok, ik_reasons = [], 0, {}
    for T in random_top_down_grasps(ik_poses, seed, clearance):
        start = time.perf_counter()
        result, _ = kin.ik_grasp(T, home)
        ik_times.append(time.perf_counter() - start)
        if result.success:
            ik_ok += 1
        else:
            ik_reasons[result.reason] = ik_reasons.get(result.reason, 0) + 1

    wall, cpu, plan_ok, plan_reasons, durations = [], [], 0, {}, []
    for T in random_top_down_grasps(plans, seed + 1, clearance):
        start, start_cpu = time.perf_counter(), time.thread_time()
        try:
            plan = planner.plan(home, T, opening)
        except PlanningError as err:
            plan_reasons[err.reason] = plan_reasons.get(err.reason, 0) + 1
            plan = None
        cpu.append(time.thread_time() - start_cpu)
        wall.append(time.perf_counter() - start)
        if plan is not None:
            plan_ok += 1
            durations.append(plan.duration)

    return {
        "plan": _figure(wall),
        "plan_cpu": _figure(cpu),
        "plan_success_rate": plan_ok / plans,
        "plan_failures": plan_reasons,
        "plan_motion_duration_s": float(np.median(durations)) if durations else float("nan"),
        "ik": _figure(ik_times),
        "ik_success_rate": ik_ok / ik_poses,
        "ik_failures": ik_reasons,
    }

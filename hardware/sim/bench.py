"""Speed figures of the simulated workcell (``executive bench``): scene build, frame render, simulation rate.

``run()`` returns a dict of figures; times are in ms as {"median_ms": ..., "p90_ms": ...};
``sim_speed_<scene>`` is simulated seconds per wall second while the arm executes a
trajectory (and the gripper controller runs) in that scene.
"""
from __future__ import annotations

import time

import numpy as np

from hardware.sim.scenes import SCENE_NAMES, build_scene_spec
from hardware.sim.workcell import SimWorkcell
from hardware.types import JointTrajectory, MotionState


def _figure(samples_s: list[float]) -> dict:
    ms = np.asarray(samples_s) * 1000.0
    return {"median_ms": float(np.median(ms)), "p90_ms": float(np.percentile(ms, 90)), "n": len(ms)}


def _timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def _sweep(arm, duration: float) -> JointTrajectory:
    """A joint-space sweep around home, inside every limit."""
    q0 = arm.joint_positions()
    times = np.linspace(0.0, duration, int(duration * 100) + 1)
    phase = np.sin(np.pi * times / duration)[:, None] ** 2
    return JointTrajectory(arm.joint_names, times, q0 + phase * np.array([0.5, -0.3, 0.3, 0.4, 0.3, 0.4]))


def run(repeats: int = 5, frames: int = 10, trajectory_s: float = 4.0, seed: int = 0, speed_scenes=("single", "cluttered")) -> dict:
    """Measure scene build time per scene type, render time per frame at 640x480 and 224x224, and simulation speed."""
    figures: dict = {}
    for name in SCENE_NAMES:
        spec_times, build_times = [], []
        for i in range(repeats):
            build_scene_spec.cache_clear()
            spec_times.append(_timed(lambda: build_scene_spec(name, seed + i)))
            cell_holder = []
            build_times.append(_timed(lambda: cell_holder.append(SimWorkcell(name, seed=seed + i, camera_size=(64, 48)))))
            cell_holder[0].close()
        figures[f"scene_spec_{name}_ms"] = _figure(spec_times)
        figures[f"workcell_build_{name}_ms"] = _figure([s + b for s, b in zip(spec_times, build_times)])
    for width, height in ((640, 480), (224, 224)):
        with SimWorkcell("cluttered", seed=seed, camera_size=(width, height)) as cell:
            samples = []
            for _ in range(frames):
                cell.robot.advance(cell.world.dt)  # a new physics state: no cached render
                samples.append(_timed(cell.robot.camera.capture))
            figures[f"render_{width}x{height}_ms"] = _figure(samples)
    for name in speed_scenes:
        with SimWorkcell(name, seed=seed, camera_size=(64, 48)) as cell:
            arm = cell.robot.arm
            arm.execute(_sweep(arm, trajectory_s))
            start_sim, start_wall = cell.robot.now(), time.perf_counter()
            while arm.status().state == MotionState.MOVING:
                cell.robot.advance(0.05)
            wall = time.perf_counter() - start_wall
            simulated = cell.robot.now() - start_sim
            figures[f"sim_speed_{name}"] = {
                "sim_s_per_wall_s": simulated / wall, "step_ms": wall / (simulated * cell.world.rate_hz) * 1000.0,
                "objects": len(cell.objects), "max_tracking_error_rad": arm.status().max_tracking_error}
    return figures

"""The full grasp cycle through hardware.kinova against the in-process rosbridge server (the executive's tree).

The tree, perception and planning are the real ones; only the robot is the
workcell behind the rosbridge-protocol server, so every command crosses the
adapter in the driver's units. Judged by the server's ground truth.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from executive.runner import Runner
from executive.tree_loading import load_tree
from hardware.kinova import write_calibration
from tests.hardware.rosbridge_sim_server import RosbridgeSimServer

REPO = Path(__file__).resolve().parents[2]
REFERENCE_WEIGHTS = REPO.parent / "shared" / "models" / "grconvnet3-cornell-rgbd-ch16.pt"
CAMERA_SIZE = (320, 240)
SPEED = 3.0
TICK_HZ = 30.0

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def grasp_net():
    if not REFERENCE_WEIGHTS.is_file():
        pytest.skip(f"reference grasp network weights absent at {REFERENCE_WEIGHTS}")
    from perception.grasp_net import GraspNetwork

    return GraspNetwork.load(REFERENCE_WEIGHTS, num_threads=1)


def click_on(server, index: int = 0) -> str:
    pixels = server.on_sim(lambda: server.cell.visible_pixels(server.cell.objects[index]))
    u, v = np.median(pixels, axis=0).astype(int)
    return f"click {u} {v}"


def kinova_runner(server, grasp_net, calibration_path: Path):
    """The default tree on a Kinova stack talking to ``server`` (click mode: no detector), and its event list."""
    from executive.stack import KinovaOptions, build_kinova_stack

    calibration = write_calibration(calibration_path, server.cell.camera.T_base_camera)
    stack = build_kinova_stack(KinovaOptions(rosbridge=server.url, calibration=calibration), grasp_net=grasp_net,
                               detector=False)
    events: list[dict] = []
    stack.events.listeners.append(events.append)
    return Runner(load_tree(REPO / "trees" / "grasp_cycle.xml"), stack, tick_hz=TICK_HZ, reproducible=False), stack, events


def test_cycle_fails_on_a_dropped_connection_and_the_next_one_picks(tmp_path, grasp_net):
    with RosbridgeSimServer("single", seed=2, speed=SPEED, camera_size=CAMERA_SIZE) as server:
        runner, stack, events = kinova_runner(server, grasp_net, tmp_path / "hand_eye.toml")
        try:
            runner.setup()
            target = server.cell.objects[0]
            start = server.on_sim(lambda: server.cell.object_pose(target))[:3, 3]
            runner.submit(click_on(server))
            picking = lambda: [e for e in events if e["event"] == "stage" and e["stage"] == "Pick"]  # noqa: E731
            assert runner.run_until(lambda: bool(picking()), int(20 * TICK_HZ)), "the cycle never reached Pick"
            goals = len(server.trajectory_goals)
            assert runner.run_until(lambda: len(server.trajectory_goals) > goals, int(10 * TICK_HZ)), "no pre-grasp motion"
            runner.run_until(lambda: False, int(0.3 * TICK_HZ))  # well inside the pre-grasp motion
            server.drop_connections()
            results = lambda: [e for e in events if e["event"] == "result"]  # noqa: E731
            assert runner.run_until(lambda: bool(results()), int(10 * TICK_HZ))
            (first,) = results()
            assert not first["success"] and first["reason"].startswith("connection_lost"), first
            failed = [e for e in events if e["event"] == "stage" and e["status"] == "failure"]
            assert failed[0]["stage"] == "Pick" and failed[0]["reason"].startswith("connection_lost")
            # The executive keeps serving: once roslibpy is back, the next instruction picks the object.
            assert runner.run_until(lambda: stack.robot.arm.connected, int(10 * TICK_HZ)), "no reconnection"
            # The driver kept running the goal while the connection was down: the adapter halts it on return
            # with in/stop (a cancel would make kinova-ros publish the empty trajectory that kills the driver).
            stops = lambda: server.service_calls.count(f"{server.driver}/in/stop")  # noqa: E731
            before = stops()
            assert runner.run_until(lambda: stops() > before or server.api_stopped, int(3 * TICK_HZ)), "the orphaned goal ran on"
            runner.run_until(lambda: False, int(0.3 * TICK_HZ))
            runner.submit(click_on(server))
            assert runner.run_until(lambda: len(results()) == 2, int(30 * TICK_HZ)), "the second cycle did not end"
            second = results()[1]
            assert second["success"], second
            end = server.on_sim(lambda: server.cell.object_pose(target))[:3, 3]
            assert np.linalg.norm(end[:2] - start[:2]) > 0.15  # carried to the drop zone
            assert server.driver_crashed is None and not server.resumed_streams and not server.cancels
        finally:
            stack.close()

"""`executive run --backend kinova` end to end: the CLI against the in-process rosbridge server picks an object."""
from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from hardware.kinova import write_calibration
from tests.hardware.rosbridge_sim_server import RosbridgeSimServer

REPO = Path(__file__).resolve().parents[2]
REFERENCE_WEIGHTS = REPO.parent / "shared" / "models" / "grconvnet3-cornell-rgbd-ch16.pt"
EXECUTIVE = [sys.executable, "-m", "executive.cli"]
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_executive_run_on_the_kinova_backend_picks_an_object(tmp_path):
    if not REFERENCE_WEIGHTS.is_file():
        pytest.skip(f"reference grasp network weights absent at {REFERENCE_WEIGHTS}")
    with RosbridgeSimServer("single", seed=2, speed=3.0, camera_size=(320, 240)) as server:
        calibration = write_calibration(tmp_path / "hand_eye.toml", server.cell.camera.T_base_camera)
        target = server.cell.objects[0]
        pixels = server.on_sim(lambda: server.cell.visible_pixels(target))
        start = server.on_sim(lambda: server.cell.object_pose(target))[:3, 3]
        u, v = np.median(pixels, axis=0).astype(int)
        done = subprocess.run(
            [*EXECUTIVE, "run", "trees/grasp_cycle.xml", "--backend", "kinova", "--rosbridge", server.url,
             "--calibration", str(calibration), "--weights", str(REFERENCE_WEIGHTS)],
            input=f"click {u} {v}\nquit\n", capture_output=True, text=True, timeout=120, cwd=REPO, env=ENV)
        assert done.returncode == 0, done.stderr
        events = [json.loads(line) for line in done.stdout.splitlines()]
        results = [e for e in events if e["event"] == "result"]
        assert len(results) == 1 and results[0]["success"], results
        end = server.on_sim(lambda: server.cell.object_pose(target))[:3, 3]
        assert np.linalg.norm(end[:2] - start[:2]) > 0.15  # carried to the drop zone
        # The server's thread handles in/stop after the client has exited; on 2 cores shared with an evaluation
        # that took more than 5 s once.
        deadline = time.monotonic() + 20.0
        while not server.api_stopped and time.monotonic() < deadline:
            time.sleep(0.05)
        assert server.api_stopped  # the run ended with the arm stopped through in/stop


def test_unreachable_bridge_is_one_line_and_exit_2(tmp_path):
    calibration = write_calibration(tmp_path / "hand_eye.toml", np.eye(4))
    url = f"ws://127.0.0.1:{_free_port()}"
    done = subprocess.run([*EXECUTIVE, "run", "--backend", "kinova", "--rosbridge", url, "--calibration", str(calibration)],
                          input="", capture_output=True, text=True, timeout=60, cwd=REPO, env=ENV)
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and url in lines[0] and "rosbridge" in lines[0], done.stderr


@pytest.mark.parametrize("args, complaint", [
    (["--backend", "kinova", "--calibration", "cal.toml"], "--rosbridge"),
    (["--backend", "kinova", "--rosbridge", "ws://127.0.0.1:9090"], "--calibration"),
])
def test_kinova_backend_needs_its_options(args, complaint):
    done = subprocess.run([*EXECUTIVE, "run", *args], input="", capture_output=True, text=True, timeout=60, cwd=REPO, env=ENV)
    assert done.returncode == 2
    assert complaint in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr

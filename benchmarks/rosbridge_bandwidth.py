"""Bytes per second over rosbridge during one grasp cycle, against the in-process kinova-ros test server.

The executive's real tree, perception and planning drive hardware.kinova; the
server (tests/hardware/rosbridge_sim_server.py) stands in for rosbridge, the
kinova-ros driver and a RealSense camera at 640x480 and ``--camera-hz``. Every
websocket frame the server sends is counted, by topic, from the click to the
cycle's result, in real time (speed 1).

    python benchmarks/rosbridge_bandwidth.py [--camera-hz 15] [--seed 2]

Needs ../shared/models' reference grasp weights (as the Kinova cycle test).
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import torch  # noqa: E402

from perception.grasp_net import GraspNetwork  # noqa: E402
from tests.hardware import rosbridge_sim_server  # noqa: E402
from tests.hardware.test_kinova_cycle import REFERENCE_WEIGHTS, TICK_HZ, click_on, kinova_runner  # noqa: E402


def count_frames(counts: dict) -> None:
    """Count every frame the server sends, by the topic its JSON names (service answers and the rest: 'other')."""
    send = rosbridge_sim_server._Client.send

    def counting(self, payload: bytes, opcode: int = 0x1) -> None:
        head = payload[:200].decode("utf-8", "replace")
        topic = head.split('"topic": "', 1)[1].split('"', 1)[0] if '"topic": "' in head else "other"
        counts[topic] = counts.get(topic, 0) + len(payload)
        send(self, payload, opcode)

    rosbridge_sim_server._Client.send = counting


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--camera-hz", type=float, default=15.0)
    parser.add_argument("--seed", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(1)
    net = GraspNetwork.load(REFERENCE_WEIGHTS, num_threads=1)
    counts: dict[str, int] = {}
    count_frames(counts)
    with rosbridge_sim_server.RosbridgeSimServer("single", seed=args.seed, speed=1.0, camera_size=(640, 480),
                                                 camera_hz=args.camera_hz) as server:
        runner, stack, events = kinova_runner(server, net, Path(tempfile.gettempdir()) / "rosbridge_bandwidth_hand_eye.toml")
        try:
            runner.setup()
            runner.run_until(lambda: False, int(1.0 * TICK_HZ))  # connected and idle
            counts.clear()
            started = time.monotonic()
            runner.submit(click_on(server))
            runner.run_until(lambda: any(e["event"] == "result" for e in events), int(120 * TICK_HZ))
            wall = time.monotonic() - started
            cycle_counts = dict(counts)
        finally:
            stack.close()
    result = next(e for e in events if e["event"] == "result")
    images = sum(v for k, v in cycle_counts.items() if "image_raw" in k)
    total = sum(cycle_counts.values())
    print(json.dumps({"camera_hz": args.camera_hz, "success": result["success"], "cycle_wall_s": round(wall, 2),
                      "bytes_total": total, "bytes_per_s": round(total / wall), "mbit_per_s": round(8 * total / wall / 1e6, 2),
                      "image_bytes": images, "by_topic": dict(sorted(cycle_counts.items(), key=lambda kv: -kv[1]))}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Fixtures for the executive's tick-level tests: a real sim stack (DIRECT, seeded, small camera) and a harness.

The grasp network is the reference checkpoint in <repo>/../shared/models/ (the
shipped weights come later); tests that need it skip when it is absent.
"""
from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest
import torch

from executive.events import encode
from executive.runner import Runner
from executive.stack import SimOptions, build_sim_stack, load_detector
from executive.tree_loading import load_tree

REPO = Path(__file__).resolve().parents[2]
REFERENCE_WEIGHTS = REPO.parent / "shared" / "models" / "grconvnet3-cornell-rgbd-ch16.pt"
TREES = REPO / "trees"
CAMERA_SIZE = (320, 240)  # small images keep perception fast; nothing asserted depends on resolution

torch.set_num_threads(1)


@pytest.fixture(scope="session")
def grasp_net():
    if not REFERENCE_WEIGHTS.is_file():
        pytest.skip(f"reference grasp network weights absent at {REFERENCE_WEIGHTS}")
    from perception.grasp_net import GraspNetwork

    return GraspNetwork.load(REFERENCE_WEIGHTS, num_threads=1)


class GroundTruthDetector:
    """Test double used only when the shipped detector weights do not exist yet: boxes of the objects
    as the scene starts, from the sim's segmentation (read here, on the test's thread: the tree calls
    ``find`` from its worker thread, which must not touch pybullet)."""

    def __init__(self, sim):
        from perception.detector import Detection

        self.detections = []
        for obj in sim.objects:
            pixels = sim.visible_pixels(obj)
            if len(pixels) and obj.category != "shape":
                (u0, v0), (u1, v1) = pixels.min(axis=0), pixels.max(axis=0)
                self.detections.append(Detection((float(u0), float(v0), float(u1 + 1), float(v1 + 1)), obj.category, 1.0))

    def find(self, frame, category):
        from perception.detector import find_category

        return find_category(self.detections, category)


class Harness:
    """A runner on a sim stack with every event recorded (and the blackboard snapshot after each stage)."""

    def __init__(self, runner: Runner):
        self.runner = runner
        self.stack = runner.stack
        self.sim = runner.stack.sim
        self.events: list[dict] = []
        self.snapshots: dict[str, dict] = {}
        self.stack.events.listeners.append(self._record)

    def _record(self, event: dict) -> None:
        encode(event)  # every event must be JSON-serialisable
        self.events.append(event)
        if event["event"] == "stage" and event["status"] == "success":
            import py_trees

            self.snapshots[event["stage"]] = dict(py_trees.blackboard.Blackboard.storage)

    def send(self, line: str, client: str = "stdin") -> None:
        self.runner.submit(line, client)

    def of(self, kind: str, **match) -> list[dict]:
        return [e for e in self.events if e["event"] == kind and all(e.get(k) == v for k, v in match.items())]

    def stages(self, instruction_id: int | None = None, status: str | None = None) -> list[tuple[str, str]]:
        return [
            (e["stage"], e["status"])
            for e in self.of("stage")
            if (instruction_id is None or e["id"] == instruction_id) and (status is None or e["status"] == status)
        ]

    def until(self, condition, max_ticks: int = 4000) -> None:
        assert self.runner.run_until(condition, max_ticks), f"condition not met within {max_ticks} ticks"

    def until_result(self, instruction_id: int, max_ticks: int = 4000) -> dict:
        self.until(lambda: bool(self.of("result", id=instruction_id)), max_ticks)
        (result,) = self.of("result", id=instruction_id)
        return result

    def click_on(self, index: int = 0) -> str:
        """A click on the middle of object ``index``'s visible pixels (ground truth used by the test only)."""
        pixels = self.sim.visible_pixels(self.sim.objects[index])
        u, v = np.median(pixels, axis=0).astype(int)
        return f"click {u} {v}"


@pytest.fixture
def make_harness(grasp_net):
    """make_harness(tree="grasp_cycle.xml", scene="single", seed=2, wrap=None) -> Harness; wrap(stack) injects faults."""
    made = []

    def make(tree: str = "grasp_cycle.xml", scene="single", seed: int = 2, wrap=None) -> Harness:
        detector, _ = load_detector(None)
        stack = build_sim_stack(
            SimOptions(scene=scene, seed=seed, camera_size=CAMERA_SIZE), grasp_net=grasp_net, detector=detector or False
        )
        if not detector:
            stack.detector = GroundTruthDetector(stack.sim)
        if wrap is not None:
            wrap(stack)
        runner = Runner(load_tree(TREES / tree), stack, tick_hz=30.0)
        runner.setup()
        made.append(stack)
        return Harness(runner)

    yield make
    for stack in made:
        stack.close()


@pytest.fixture
def serving(make_harness):
    """serving(open_channel) -> (harness, channel): ``open_channel(runner)`` starts a channel (the TCP server,
    the console) on a fresh harness, whose runner then loops in a thread until the test ends."""
    started = []

    def start(open_channel):
        h = make_harness()
        channel = open_channel(h.runner)
        loop = threading.Thread(target=h.runner.run, daemon=True)
        loop.start()
        started.append((h, channel, loop))
        return h, channel

    yield start
    for h, channel, loop in started:
        h.runner.interrupt(0)
        loop.join(timeout=30)
        channel.close()
        assert not loop.is_alive()

"""The stack: every object the tree's leaves use, handed to each behaviour's ``setup``.

A tree file says *what* the cycle does; the stack says *with what*: the robot,
the grasp network, the segmenter, the detector, the correction parameters, the
planner, the instruction queue, the event log and one worker thread for the
work that must not block a tick (network inference, segmentation, planning).
"""
from __future__ import annotations

import sys

from concurrent.futures import Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from executive.defaults import DEFAULT_SCENE, DEFAULT_SEED
from executive.events import EventLog
from executive.instructions import InstructionQueue
from executive.results import CycleResults
from hardware.interfaces import Robot


@dataclass
class Stack:
    """The robot and the libraries the behaviours call, plus the executive's own services.

    Perception and planning members are duck-typed (grasp_net.predict(frame),
    segment(frame, prompt), segment_objects(frame), detector.find(frame, category), shapes.probabilities(frame,
    masks), planner.plan/move_to/retreat) so tests can wrap the real ones to inject faults. Without ``shapes``
    category mode takes the detector's box alone.
    """

    robot: Robot
    grasp_net: Any
    segment: Callable
    detector: Any
    planner: Any
    correction_params: Any
    home: np.ndarray
    instructions: InstructionQueue = field(default_factory=InstructionQueue)
    events: EventLog = field(default_factory=EventLog)
    worker: ThreadPoolExecutor = field(default_factory=lambda: ThreadPoolExecutor(1, thread_name_prefix="stage-worker"))
    results: CycleResults = field(default_factory=CycleResults)  # the running cycle's result, from its events
    image_dir: Path | None = None
    categories: tuple[str, ...] = ()
    image_size: tuple[int, int] = (640, 480)  # (width, height) of the camera image
    detector_error: str | None = None  # why there is no detector (category instructions are then rejected)
    segment_objects: Callable | None = None  # every object in view (category mode's shape search)
    shapes: Any = None  # the shape classifier (perception.shape); None: the detector's box alone
    sim: Any = None  # the SimWorkcell when the backend is the simulation (ground truth for tests only)

    def __post_init__(self) -> None:
        self.events.clock = self.robot.now
        self.events.listeners.append(self.results)
        self._pending: set[Future] = set()

    def submit(self, fn: Callable, *args: Any) -> Future:
        """Run ``fn(*args)`` on the worker thread (the leaves poll the future)."""
        future = self.worker.submit(fn, *args)
        self._pending.add(future)
        future.add_done_callback(self._pending.discard)
        return future

    def wait_for_work(self, timeout: float | None = None) -> bool:
        """Wait until every submitted job is done (the runner's reproducible mode); False if ``timeout`` passed first."""
        _, not_done = wait(list(self._pending), timeout=timeout)
        return not not_done

    def close(self) -> None:
        """Stop the worker and release the robot."""
        self.worker.shutdown(wait=True, cancel_futures=True)
        self.robot.shutdown()


@dataclass(frozen=True)
class SimOptions:
    """How to build a simulated stack (the ``executive run`` options)."""

    scene: str | Path = DEFAULT_SCENE
    seed: int = DEFAULT_SEED
    gui: bool = False
    realtime: bool = False
    camera_size: tuple[int, int] = (640, 480)
    depth_noise: bool = True
    world: str = "plain"  # "randomised": shape variants, colours, textures, light, camera pose and depth faults drawn from the seed
    weights: Path | None = None  # grasp network; None = the shipped weights
    detector_weights: Path | None = None  # None = the shipped detector
    image_dir: Path | None = None


def load_grasp_net(weights: Path | None):
    """The grasp network; PerceptionError('missing_weights', ...) when the file is absent."""
    from perception.grasp_net import GraspNetwork

    return GraspNetwork.load(weights)


def load_detector(weights: Path | None):
    """(detector, None), or (None, why) when its weights cannot be loaded: clicks still work without it."""
    from perception.detector import Detector
    from perception.errors import PerceptionError

    try:
        return Detector.load(weights), None
    except PerceptionError as exc:
        return None, str(exc)


def load_shapes():
    """The shipped shape classifier, or None when its weights cannot be loaded (with a warning: category
    mode then takes the detector's box alone, as before the classifier)."""
    from perception.errors import PerceptionError
    from perception.shape import ShapeClassifier

    try:
        return ShapeClassifier.load()
    except PerceptionError as exc:
        print(f"executive: warning: {exc}; category mode takes the detector's box alone", file=sys.stderr)
        return None


def _libraries(weights: Path | None, detector_weights: Path | None, grasp_net=None, detector=None) -> dict:
    """The perception and motion members of a stack, the same for every robot backend."""
    if grasp_net is None:
        grasp_net = load_grasp_net(weights)
    detector_error = None
    if detector is None:
        detector, detector_error = load_detector(detector_weights)

    from hardware.robot_description import load_description
    from motion.planning import PickAndPlacePlanner
    from perception.correction import CorrectionParams
    from perception.detector import CATEGORIES
    from perception.segmentation import segment, segment_objects
    return dict(
        grasp_net=grasp_net,
        segment=segment,
        segment_objects=segment_objects,
        detector=detector,
        shapes=load_shapes() if detector else None,
        planner=PickAndPlacePlanner(),
        correction_params=CorrectionParams(),
        home=np.asarray(load_description().home, dtype=float),
        categories=tuple(getattr(detector, "classes", None) or CATEGORIES),  # what this detector can find
        detector_error=detector_error,
    )


def build_sim_stack(options: SimOptions, grasp_net=None, detector=None) -> Stack:
    """A stack on the pybullet workcell with the real perception and motion libraries.

    Pass already loaded ``grasp_net`` / ``detector`` to share them between stacks (tests).
    Without a detector, category instructions are rejected (reason ``detector_unavailable``).
    """
    libraries = _libraries(options.weights, options.detector_weights, grasp_net, detector)

    from hardware.sim import SimWorkcell
    from hardware.sim.randomised import world_scene
    scene, variation = world_scene(options.world, options.scene, options.seed)
    sim = SimWorkcell(
        scene=scene,
        seed=options.seed,
        gui=options.gui,
        realtime=options.realtime,
        depth_noise=options.depth_noise,
        camera_size=options.camera_size,
        variation=variation,
    )
    return Stack(robot=sim.robot, image_dir=options.image_dir, sim=sim, image_size=tuple(options.camera_size), **libraries)


@dataclass(frozen=True)
class KinovaOptions:
    """How to build a stack on the real Jaco2 (``executive run --backend kinova``)."""

    rosbridge: str  # ws://HOST:PORT of rosbridge on the robot's ROS machine
    calibration: Path  # hand-eye calibration file (T_base_camera), see docs/kinova.md
    timeout: float = 5.0  # s to reach rosbridge and hear the driver, the action servers and the camera
    weights: Path | None = None
    detector_weights: Path | None = None
    image_dir: Path | None = None


def build_kinova_stack(options: KinovaOptions, grasp_net=None, detector=None) -> Stack:
    """A stack on the real Jaco2 through kinova-ros over rosbridge (hardware.kinova), with the same libraries.

    Connects first, so an unreachable bridge or a silent driver fails within the timeout (HardwareError)
    before the networks load.
    """
    from hardware.kinova import connect

    robot = connect(options.rosbridge, options.calibration, timeout=options.timeout)
    try:
        libraries = _libraries(options.weights, options.detector_weights, grasp_net, detector)
    except BaseException:
        robot.shutdown()
        raise
    return Stack(robot=robot, image_dir=options.image_dir, image_size=robot.camera.image_size, **libraries)

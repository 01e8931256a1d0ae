"""Executive benchmark: the tree's own cost per tick, and the latency from instruction to first arm motion.

``run()`` measures two figures (milliseconds, median and p90):

- ``tick_overhead``: one tick of the default tree with every stage's work
  removed (each stage leaf is a subclass whose initialise/update return at
  once; the instruction wait, the cancel guard and the report stay real),
  held mid-cycle at the Pick stage, so a tick walks the whole running branch:
  the cycle sequence, the cancel guard (a Parallel), the bounded retry, the
  attempt's sequence and the leaf, including the stage-event bookkeeping.
- ``tick_overhead_console``: the same with the operator console attached (executive.console) and one page
  connected and subscribed, reading every message: the post-tick status snapshot and the camera wrapper
  are in each tick.
- ``idle_preview``: what the console's preview costs the runner's thread between ticks while idle (at
  most every executive.console.IDLE_FRAME_PERIOD_S, never during a cycle), on the default scene:
  ``moving`` renders anew after a physics step (as with --realtime), ``still`` is the render cache's copy
  (the reproducible simulation's clock stands still while idle).
- ``instruction_to_first_motion``: wall time from the accepted acknowledgement
  of a click on the default scene's first object to the first ``arm.execute``
  call (perception, target selection, correction and planning included), each
  run on a fresh simulation with the real tree, runner and libraries.
"""
from __future__ import annotations

import asyncio
import statistics
import threading
import time
import types
from pathlib import Path

import numpy as np
from py_trees.common import Status

from executive.behaviours import REGISTRY
from executive.behaviours.base import StageBehaviour, stage_label
from executive.events import EventLog
from executive.instructions import InstructionQueue, Request
from executive.defaults import DEFAULT_SCENE, DEFAULT_SEED, DEFAULT_TICK_HZ
from executive.stack import SimOptions, Stack, build_sim_stack
from executive.tree_loading import TREE_FILE, load_tree
from hardware.interfaces import Robot


def _figure(samples_ms: list[float]) -> dict:
    return {
        "median_ms": round(statistics.median(samples_ms), 4),
        "p90_ms": round(float(np.percentile(samples_ms, 90)), 4),
        "n": len(samples_ms),
    }


def _instant(cls: type, hold: bool) -> type:
    """A subclass of a leaf whose stage work is gone: it finishes at once (or stays RUNNING if ``hold``)."""

    def body(namespace: dict) -> None:
        namespace["setup"] = lambda self, **kwargs: setattr(self, "stack", kwargs["stack"])
        namespace["initialise"] = lambda self: None
        namespace["update"] = lambda self: Status.RUNNING if hold else Status.SUCCESS
        namespace["terminate"] = lambda self, new_status: None

    return types.new_class(cls.__name__, (cls,), {"register": False}, body)


def _watching_page(url: str) -> threading.Thread:
    """A console page's websocket in a daemon thread: subscribes, then reads every message until closed."""
    import aiohttp

    async def watch() -> None:
        async with aiohttp.ClientSession() as session, session.ws_connect(url) as socket:
            await socket.send_str("subscribe")
            async for _ in socket:
                pass

    thread = threading.Thread(target=asyncio.run, args=(watch(),), name="bench-page", daemon=True)
    thread.start()
    return thread


def tick_overhead(ticks: int = 2000, held_stage: str = "Pick", tree_file: Path = TREE_FILE, console: bool = False) -> dict:
    """Per-tick time of the tree itself, held at ``held_stage`` (a leaf name in the tree); with ``console``,
    the operator console attached and one page watching."""
    registry = {  # stage leaves lose their work; the instruction wait, cancel guard and report stay real
        tag: _instant(cls, hold=False) if issubclass(cls, StageBehaviour) and cls.STAGE else cls
        for tag, cls in REGISTRY.items()
    }
    tree = load_tree(tree_file, registry)
    clock = [0.0]
    robot = Robot(arm=None, gripper=None, camera=None, now=lambda: clock[0], advance=None, shutdown=lambda: None, name="clock")
    stack = Stack(robot=robot, grasp_net=None, segment=None, detector=None, planner=None, correction_params=None,
                  home=np.zeros(6), instructions=InstructionQueue(), events=EventLog())
    tree.setup(stack=stack)
    for node in tree.root.iterate():
        if stage_label(node.name) == held_stage:
            node.update = lambda: Status.RUNNING
    attached = None
    if console:
        from executive.console import Console
        from executive.runner import Runner

        runner = Runner(tree, stack)
        attached = Console(runner).start()
        page = _watching_page(f"ws://127.0.0.1:{attached.address[1]}/socket")
        deadline = time.monotonic() + 10.0
        while not stack.events.subscribers and page.is_alive() and time.monotonic() < deadline:
            runner.handle_inbox()  # the page's connection and its subscribe line
            time.sleep(0.01)
        if not stack.events.subscribers:
            attached.close()
            raise RuntimeError("the console's page did not subscribe within 10 s")
    try:
        return _held_ticks(tree, stack, clock, ticks, held_stage)
    finally:
        if attached is not None:
            attached.close()


def _held_ticks(tree, stack: Stack, clock: list, ticks: int, held_stage: str) -> dict:
    stack.instructions.accept(Request("click", u=1, v=1), "bench")
    for _ in range(5):  # run into the held stage
        tree.tick()
    tip = tree.root.tip()
    if tip is None or stage_label(tip.name) != held_stage:
        raise RuntimeError(f"the tree did not reach {held_stage!r} (tip: {tip.name if tip else None})")
    samples = []
    for _ in range(ticks):
        start = time.perf_counter()
        tree.tick()  # what the runner calls each iteration
        samples.append((time.perf_counter() - start) * 1000.0)
        clock[0] += 1 / 30
    return {**_figure(samples), "nodes": sum(1 for _ in tree.root.iterate()), "held_at": held_stage}


def idle_preview(renders: int = 20, camera_size: tuple[int, int] = (640, 480)) -> dict:
    """Wall ms of one console preview image on the default scene, after a physics step and with none."""
    from executive.console import idle_image_source

    stack = build_sim_stack(SimOptions(scene=DEFAULT_SCENE, seed=DEFAULT_SEED, camera_size=camera_size),
                            grasp_net=False, detector=False)
    try:
        preview = idle_image_source(stack)
        moving, still = [], []
        for _ in range(renders):
            stack.robot.advance(1 / DEFAULT_TICK_HZ)
            for samples in (moving, still):
                start = time.perf_counter()
                preview()
                samples.append((time.perf_counter() - start) * 1000.0)
    finally:
        stack.close()
    return {"moving": _figure(moving), "still": _figure(still), "camera": f"{camera_size[0]}x{camera_size[1]}"}


def instruction_to_first_motion(weights: str | Path | None = None, runs: int = 3, scene: tuple = (DEFAULT_SCENE, DEFAULT_SEED),
                                camera_size: tuple[int, int] = (640, 480), tick_hz: float = DEFAULT_TICK_HZ) -> dict:
    """Wall ms from the accepted ack of a click on object 0 of ``scene`` to the first arm.execute, per fresh run."""
    from executive.runner import Runner
    from executive.stack import load_grasp_net

    net = load_grasp_net(Path(weights) if weights else None)
    samples, robot_s = [], []
    for _ in range(runs):
        stack = build_sim_stack(SimOptions(scene=scene[0], seed=scene[1], camera_size=camera_size), grasp_net=net)
        try:
            marks: dict[str, float] = {}
            execute = stack.robot.arm.execute

            def first_motion(trajectory, execute=execute, marks=marks):
                marks.setdefault("motion", time.perf_counter())
                marks.setdefault("motion_robot", stack.robot.now())
                return execute(trajectory)

            stack.robot.arm.execute = first_motion
            stack.events.listeners.append(
                lambda e: e["event"] == "ack" and e.get("accepted") and marks.setdefault("ack", time.perf_counter())
            )
            stack.events.listeners.append(lambda e: e["event"] == "ack" and marks.setdefault("ack_robot", stack.robot.now()))
            runner = Runner(load_tree(TREE_FILE), stack, tick_hz=tick_hz)
            runner.setup()
            pixels = stack.sim.visible_pixels(stack.sim.objects[0])
            u, v = np.median(pixels, axis=0).astype(int)
            runner.submit(f"click {u} {v}", "bench")
            if not runner.run_until(lambda: "motion" in marks or stack.instructions.idle, 3000):
                raise RuntimeError("no arm motion within 3000 ticks")
            if "motion" not in marks:
                raise RuntimeError("the cycle ended before any arm motion (no grasp planned)")
            samples.append((marks["motion"] - marks["ack"]) * 1000.0)
            robot_s.append(marks["motion_robot"] - marks["ack_robot"])
        finally:
            stack.close()
    return {**_figure(samples), "robot_time_s": round(statistics.median(robot_s), 4),
            "scene": f"{scene[0]} seed {scene[1]}", "camera": f"{camera_size[0]}x{camera_size[1]}"}


def run(weights: str | Path | None = None, ticks: int = 2000, runs: int = 3, **options) -> dict:
    """Every figure; ``weights`` is the grasp network (None: the shipped weights)."""
    return {
        "tick_overhead": tick_overhead(ticks=ticks),
        "tick_overhead_console": tick_overhead(ticks=ticks, console=True),
        "idle_preview": idle_preview(),
        "instruction_to_first_motion": instruction_to_first_motion(weights=weights, runs=runs, **options),
    }

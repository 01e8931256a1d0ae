"""``executive run [TREE]``: run the grasp cycle of a tree file on the simulated arm (or, with ``--backend
kinova``, a real Jaco2 over rosbridge, see docs/kinova.md), taking instructions from stdin (or TCP clients
with ``--listen``) and writing JSON events to stdout (or ``--events FILE``).

Instructions, one per line: ``click U V``, ``grasp CATEGORY``, ``cancel [ID]``,
``stop``, ``status``, ``quit`` (or the JSON forms, see executive.instructions).
End of input or ``quit`` lets the running and queued cycles finish, then
exits 0 with the arm stopped. Ctrl-C / SIGTERM stops the arm and exits at
once (130 / 143), reporting the withdrawn instructions as ``interrupted``.
"""
from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from executive.defaults import DEFAULT_SCENE, DEFAULT_SEED, DEFAULT_TICK_HZ

NAME = "run"
HELP = "run the grasp cycle of a tree file on the simulated (or a real) Jaco2, instructions from stdin or TCP"


def _positive(text: str) -> float:
    value = float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


EPILOG = """instructions (one per line on stdin or a TCP connection; JSON forms like {"op": "click", "u": 312, "v": 240}):
  click U V        grasp the object at pixel (U, V) of the camera image
  grasp CATEGORY   grasp an object of that category (needs the detector)
  cancel [ID]      pre-empt the running cycle (the arm stops within one tick), or withdraw a queued one
  stop             halt the arm at once and withdraw the running and queued instructions
  status           what runs, what is queued, the robot clock
  subscribe        (TCP) receive every event, not only your own acks and results
  quit             finish the running and queued cycles, then exit 0 (TCP: close this connection)
Every instruction gets one ack (accepted with an id, or rejected with a reason); every accepted
click/grasp gets one result. Grasp instructions that arrive mid-cycle are queued in order.
Events are JSON lines: ack, cycle, stage (id, stage, status, duration_ms), result (success, reason,
raw and corrected grasp in pixels and base frame, timings_ms).

example:
  printf 'grasp banana\\nquit\\n' | executive run trees/grasp_cycle.xml
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.epilog = EPILOG
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.add_argument("tree", type=Path, nargs="?", help="BehaviorTree.CPP v4 XML file (default: trees/grasp_cycle.xml)")
    parser.add_argument("--backend", choices=("sim", "kinova"), default="sim",
                        help="robot backend: sim (pybullet) or kinova (a real Jaco2 through kinova-ros over rosbridge, "
                             "see docs/kinova.md) (default: sim)")
    parser.add_argument("--rosbridge", metavar="URL", help="kinova: rosbridge on the robot's ROS machine, e.g. ws://192.168.1.10:9090")
    parser.add_argument("--calibration", type=Path, metavar="FILE",
                        help="kinova: hand-eye calibration file with the camera pose T_base_camera (TOML, see docs/kinova.md)")
    parser.add_argument("--scene", default=DEFAULT_SCENE,
                        help="single | cluttered | stacked | a scene JSON file (default: the embedded scene "
                             "hardware/sim/default_scene.json)")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED, help=f"scene seed (default: {DEFAULT_SEED})")
    parser.add_argument("--listen", metavar="HOST:PORT",
                        help="serve instructions to TCP clients (loopback unless HOST says otherwise) instead of stdin")
    parser.add_argument("--events", type=Path, metavar="FILE", help="write the event log here instead of stdout")
    parser.add_argument("--save-images", type=Path, metavar="DIR",
                        help="per cycle, save the camera image with raw (red) and corrected (blue) grasps and the mask")
    parser.add_argument("--tick-hz", type=_positive, default=DEFAULT_TICK_HZ,
                        help=f"tree ticks per second of robot time (default: {DEFAULT_TICK_HZ:g})")
    parser.add_argument("--realtime", action="store_true", help="pace the simulation to the wall clock")
    parser.add_argument("--gui", action="store_true", help="show the pybullet GUI (implies nothing about pacing)")
    parser.add_argument("--weights", type=Path, metavar="FILE",
                        help="grasp network weights (default: the shipped perception/weights/grasp_net.pt)")
    parser.add_argument("--detector-weights", type=Path, metavar="FILE",
                        help="detector weights (default: the shipped perception/weights/detector.pt)")
    parser.add_argument("--camera-size", type=int, nargs=2, metavar=("W", "H"), default=(640, 480),
                        help="camera image size in pixels (default: 640 480)")


def run(args: argparse.Namespace) -> int:
    from executive.errors import UserError

    kinova = args.backend == "kinova"
    if kinova and not args.rosbridge:
        raise UserError("--backend kinova needs --rosbridge ws://HOST:PORT (rosbridge on the robot's ROS machine)")
    if kinova and args.calibration is None:
        raise UserError("--backend kinova needs --calibration FILE (the hand-eye calibration, see docs/kinova.md)")
    from executive.channels import TcpServer, parse_listen, start_stdin_reader
    from executive.events import TextSink
    from executive.runner import Runner
    from executive.stack import KinovaOptions, SimOptions, build_kinova_stack, build_sim_stack
    from executive.tree_loading import TREE_FILE, load_tree
    from perception.errors import PerceptionError

    tree = load_tree(args.tree or TREE_FILE)  # validated before anything is built or moves
    listen = parse_listen(args.listen) if args.listen else None
    if args.weights is not None and not args.weights.is_file():
        raise UserError(f"--weights {args.weights}: no such file")
    try:
        if kinova:
            stack = build_kinova_stack(KinovaOptions(
                rosbridge=args.rosbridge, calibration=args.calibration, weights=args.weights,
                detector_weights=args.detector_weights, image_dir=args.save_images,
            ))
        else:
            stack = build_sim_stack(SimOptions(
                scene=args.scene, seed=args.seed, gui=args.gui, realtime=args.realtime,
                camera_size=tuple(args.camera_size), weights=args.weights, detector_weights=args.detector_weights,
                image_dir=args.save_images,
            ))
    except PerceptionError as exc:
        raise UserError(str(exc)) from None
    if stack.detector is None:
        print(f"executive run: warning: {stack.detector_error}; category instructions will be rejected", file=sys.stderr)
    stdout = TextSink(sys.stdout)
    log = TextSink.to_file(args.events) if args.events else stdout
    stack.events.log_sinks.append(log)
    if args.events:  # the stdin user still sees its own acks and results
        stack.events.replies["stdin"] = stdout
    # A real arm's clock is the wall clock: ticks must not wait for perception jobs.
    runner = Runner(tree, stack, tick_hz=args.tick_hz, reproducible=not (args.realtime or kinova))
    previous = {sig: signal.signal(sig, lambda signum, frame: runner.interrupt(128 + signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    server = None
    try:
        runner.setup()
        if listen is not None:
            server = TcpServer(runner, *listen).start()
            print(f"executive run: listening on {server.address[0]}:{server.address[1]}", file=sys.stderr)
        else:
            start_stdin_reader(runner)
        return runner.run()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if server is not None:
            server.close()
        stack.close()
        log.close()

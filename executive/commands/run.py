"""``executive run [TREE]``: run the grasp cycle of a tree file on the simulated arm (or, with ``--backend
kinova``, a real Jaco2 over rosbridge, see docs/kinova.md), taking instructions from stdin (or TCP clients
with ``--listen``), and from the pages of the operator console with ``--ui`` (executive.console), and writing
JSON events to stdout (or ``--events FILE``).

Instructions, one per line: ``click U V``, ``grasp CATEGORY``, ``cancel [ID]``,
``stop``, ``status``, ``quit`` (or the JSON forms, see executive.instructions).
End of input or ``quit`` lets the running and queued cycles finish, then
exits 0 with the arm stopped. Ctrl-C / SIGTERM stops the arm and exits at
once (130 / 143), reporting the withdrawn instructions as ``interrupted``.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path

from executive import arguments
from executive.defaults import (DEFAULT_IDLE_TIMEOUT_S, DEFAULT_MAX_CLIENTS, DEFAULT_SCENE, DEFAULT_SEED,
                                DEFAULT_TICK_HZ, MAX_TICK_HZ, MIN_TICK_HZ)

NAME = "run"
HELP = "run the grasp cycle of a tree file on the simulated (or a real) Jaco2, instructions from stdin or TCP"
# The executive's perception crops and scales the camera image; below this it has too little to work with.
MIN_CAMERA_SIDE, MAX_CAMERA_SIDE = 64, 4096


EPILOG = """instructions (one per line on stdin or a TCP connection; JSON forms like {"op": "click", "u": 312, "v": 240}):
  click U V        grasp the object at pixel (U, V) of the camera image
  grasp CATEGORY   grasp an object of that category (needs the detector)
  cancel [ID]      pre-empt the running cycle (the arm stops within one tick), or withdraw a queued one
  stop             halt the arm at once and withdraw the running and queued instructions
  status           what runs, what is queued, the robot clock
  subscribe        (TCP, console) receive every event, not only your own acks and results
  quit             finish the running and queued cycles, then exit 0 (TCP: close this connection once
                   the results of its own instructions have been sent)
  auth TOKEN       (TCP, with --token-file) the first line of every connection
Every instruction gets one ack (accepted with an id, or rejected with a reason); every accepted
click/grasp gets one result. Grasp instructions that arrive mid-cycle are queued in order.
Events are JSON lines: ack, cycle, stage (id, stage, status, duration_ms), result (success, reason,
raw and corrected grasp in pixels and base frame, timings_ms).

remote control: --listen binds to loopback unless HOST names another address; any other address needs
--token-file (the clients' first line is `auth TOKEN`). There is no TLS: tunnel the port over SSH elsewhere.

operator console: --ui [HOST:]PORT serves a web page beside stdin or --listen (open the printed URL): the
live camera image with the last cycle's mask, grasps and box, click to grasp, a category picker, the tree
as it ticks, stages, results, acks, Cancel and Stop. Same instructions, same token rule.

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
    parser.add_argument("--seed", type=arguments.seed, default=DEFAULT_SEED, help=f"scene seed (default: {DEFAULT_SEED})")
    parser.add_argument("--listen", metavar="HOST:PORT",
                        help="serve instructions to TCP clients (loopback unless HOST says otherwise) instead of stdin")
    parser.add_argument("--ui", metavar="[HOST:]PORT",
                        help="also serve the operator console, a web page (loopback unless HOST says otherwise; "
                             "0 for any free port): camera, click to grasp, categories, the tree, Stop")
    parser.add_argument("--token-file", type=Path, metavar="FILE",
                        help="a shared secret (one line, at least 16 characters) every TCP client and console page must send "
                             "first as `auth TOKEN`; required to --listen or --ui on an address other than loopback")
    parser.add_argument("--max-clients", type=arguments.integer(1, 256), default=DEFAULT_MAX_CLIENTS,
                        help=f"TCP clients served at once, and console pages apart from them; more are refused "
                             f"(default: {DEFAULT_MAX_CLIENTS})")
    parser.add_argument("--idle-timeout", type=arguments.number(1.0, 86400.0), default=DEFAULT_IDLE_TIMEOUT_S,
                        metavar="S", help="close a TCP client that sends and receives nothing for S seconds "
                                          f"(default: {DEFAULT_IDLE_TIMEOUT_S:g})")
    parser.add_argument("--events", type=Path, metavar="FILE", help="write the event log here instead of stdout")
    parser.add_argument("--save-images", type=Path, metavar="DIR",
                        help="per cycle, save the camera image with raw (red) and corrected (blue) grasps and the mask")
    parser.add_argument("--tick-hz", type=arguments.number(MIN_TICK_HZ, MAX_TICK_HZ), default=DEFAULT_TICK_HZ,
                        help=f"tree ticks per second of robot time, {MIN_TICK_HZ:g}..{MAX_TICK_HZ:g} "
                             f"(default: {DEFAULT_TICK_HZ:g})")
    parser.add_argument("--realtime", action="store_true", help="pace the simulation to the wall clock")
    parser.add_argument("--gui", action="store_true", help="show the pybullet GUI (implies nothing about pacing)")
    parser.add_argument("--weights", type=Path, metavar="FILE",
                        help="grasp network weights (default: the shipped perception/weights/grasp_net.pt)")
    parser.add_argument("--detector-weights", type=Path, metavar="FILE",
                        help="detector weights (default: the shipped perception/weights/detector.pt)")
    parser.add_argument("--camera-size", type=arguments.integer(MIN_CAMERA_SIDE, MAX_CAMERA_SIDE), nargs=2,
                        metavar=("W", "H"), default=(640, 480),
                        help=f"camera image size in pixels, each {MIN_CAMERA_SIDE}..{MAX_CAMERA_SIDE} (default: 640 480)")


def run(args: argparse.Namespace) -> int:
    from executive.errors import UserError

    kinova = args.backend == "kinova"
    if kinova and not args.rosbridge:
        raise UserError("--backend kinova needs --rosbridge ws://HOST:PORT (rosbridge on the robot's ROS machine)")
    if kinova and args.calibration is None:
        raise UserError("--backend kinova needs --calibration FILE (the hand-eye calibration, see docs/kinova.md)")
    from executive.channels import TcpServer, guarded_address, read_token_file, start_stdin_reader
    from executive.events import TextSink
    from executive.runner import Runner
    from executive.tree_loading import TREE_FILE, load_tree

    # Everything the user gave is checked before anything is built or moves.
    tree = load_tree(args.tree or TREE_FILE)
    token = read_token_file(args.token_file) if args.token_file else None
    listen = guarded_address(args.listen, "--listen", token, asks="clients then send `auth TOKEN` first",
                             verb="listen") if args.listen else None
    if args.token_file and listen is None and args.ui is None:
        raise UserError("--token-file guards TCP clients and console pages: use it with --listen HOST:PORT or --ui HOST:PORT")
    console_socket = None
    if args.ui is not None:
        from executive.console import ui_socket
        console_socket = ui_socket(args.ui, token)  # bound now: a port in use is told before anything is built
    for option in ("weights", "detector_weights", "calibration"):
        path = getattr(args, option)
        if path is not None and not path.is_file():
            raise UserError(f"--{option.replace('_', '-')} {path}: no such file")
    if args.save_images is not None:
        try:
            args.save_images.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"--save-images {args.save_images}: cannot make the folder ({exc.strerror})") from None
    try:
        log = TextSink.to_file(args.events) if args.events else None
    except OSError as exc:
        raise UserError(f"--events {args.events}: cannot write the event log there ({exc.strerror})") from None
    if args.gui and not os.environ.get("DISPLAY"):
        raise UserError("--gui needs a display (DISPLAY is not set): run without --gui, or under xvfb-run")
    events_out, saved_stdout = _events_stream(args.gui)
    try:
        stack = _build_stack(args, kinova)
    except BaseException:
        if log is not None:
            log.close()
        _restore_stdout(events_out, saved_stdout)
        raise
    if stack.detector is None:
        print(f"executive run: warning: {stack.detector_error}; category instructions will be rejected", file=sys.stderr)
    stdout = TextSink(events_out)
    if log is None:
        log = stdout
    else:  # the stdin user still sees its own acks and results
        stack.events.replies["stdin"] = stdout
    stack.events.log_sinks.append(log)
    # A real arm's clock is the wall clock: ticks must not wait for perception jobs.
    runner = Runner(tree, stack, tick_hz=args.tick_hz, reproducible=not (args.realtime or kinova))
    previous = {sig: signal.signal(sig, lambda signum, frame: runner.interrupt(128 + signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    server = console = None
    try:
        runner.setup()
        if console_socket is not None:
            from executive.console import Console
            console = Console(runner, console_socket, token=token, max_clients=args.max_clients).start()
            guard = "pages must give the token first" if token else "loopback only"
            print(f"executive run: console at {console.url} ({guard}; no TLS)", file=sys.stderr)
        if listen is not None:
            server = TcpServer(runner, *listen, token=token, max_clients=args.max_clients,
                               idle_timeout_s=args.idle_timeout).start()
            guard = "clients must send `auth TOKEN` first" if token else "loopback only"
            print(f"executive run: listening on {server.address[0]}:{server.address[1]} ({guard}; no TLS)", file=sys.stderr)
        else:
            start_stdin_reader(runner)
        return runner.run()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if server is not None:
            server.close()
        if console is not None:
            console.close()
        stack.close()
        log.close()
        _restore_stdout(events_out, saved_stdout)


def _events_stream(gui: bool):
    """(the stream events are written to, the saved stdout descriptor or None).

    pybullet's GUI prints onto file descriptor 1 from C ("startThreads creating 1 threads..."), which would
    land in the JSON event stream: with --gui the events get their own copy of stdout and descriptor 1 is
    pointed at stderr for as long as the run lasts.
    """
    if not gui:
        return sys.stdout, None
    sys.stdout.flush()
    saved = os.dup(1)
    events = os.fdopen(os.dup(1), "w", buffering=1, encoding="utf-8")
    os.dup2(2, 1)
    return events, saved


def _restore_stdout(events_out, saved: int | None) -> None:
    if saved is None:
        return
    sys.stdout.flush()
    events_out.close()
    os.dup2(saved, 1)
    os.close(saved)


def _build_stack(args: argparse.Namespace, kinova: bool):
    from executive.errors import UserError
    from executive.stack import KinovaOptions, SimOptions, build_kinova_stack, build_sim_stack
    from perception.errors import PerceptionError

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
    return stack

"""``executive scene``: build a simulated scene and write the camera's view with ground truth to a folder."""
from __future__ import annotations

import argparse

from executive import arguments

NAME = "scene"
HELP = "Build a simulated scene (single / cluttered / stacked or a JSON scene file) and write rgb, depth, camera and object files."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--scene", default="single", help="scene name (single, cluttered, stacked) or a .json scene file")
    parser.add_argument("--seed", type=arguments.seed, default=0, help="seed of the scene and the depth noise (default 0)")
    parser.add_argument("--out", required=True, help="output folder (created if missing)")
    parser.add_argument("--no-noise", action="store_true", help="write noise-free depth")
    parser.add_argument("--width", type=arguments.image_side, default=640, help="image width in pixels (default 640)")
    parser.add_argument("--height", type=arguments.image_side, default=480, help="image height in pixels (default 480)")
    parser.add_argument("--gui", action="store_true", help="show the pybullet GUI while building")


def run(args: argparse.Namespace) -> int:
    from executive.errors import UserError
    from hardware.sim.export import write_scene_files
    from hardware.sim.workcell import SimWorkcell

    if not (8 <= args.width <= 4096 and 8 <= args.height <= 4096):
        raise UserError(f"--width/--height {args.width}x{args.height}: use 8 to 4096 pixels")
    with SimWorkcell(args.scene, seed=args.seed, gui=args.gui, depth_noise=not args.no_noise,
                     camera_size=(args.width, args.height)) as workcell:
        paths = write_scene_files(workcell, args.out)
        print(f"scene {workcell.scene.name} seed {args.seed}: {len(workcell.objects)} objects -> {args.out} "
              f"({', '.join(p.name for p in paths.values())})")
    return 0

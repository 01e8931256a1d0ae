"""``executive train-grasp-net``: render labelled grasp data from the simulation and/or train the grasp network on it.

Typical use (the shipped weights were made this way; see perception/weights/grasp_net.json)::

    executive train-grasp-net --data /work/data/grasp --generate 1200 --trials 150
    executive train-grasp-net --data /work/data/grasp --out perception/weights/grasp_net.pt --epochs 12

``--resume`` continues an interrupted training from its last finished epoch;
generation resumes by itself (images already on disk are kept).

For generalization (issue #23), data of the randomised world with the household families, and a network
fine-tuned on it with pixel-scale augmentation::

    executive train-grasp-net --data /work/data/grasp_rw --generate 1200 --world randomised --objects household
    executive train-grasp-net --data /work/data/grasp_rw --out /work/runs/grasp_rw.pt --init perception/weights/grasp_net.pt --scale-jitter 0.15

and ``--extra-data /work/data/grasp`` trains on the plain set beside it.
"""
from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

from executive.errors import UserError

from executive import arguments

NAME = "train-grasp-net"
HELP = ("Render labelled grasp data from the simulated workcell (--generate N, --trials N) and/or train the "
        "grasp network on it (--out FILE).")
REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_REFERENCE = REPO_ROOT.parent / "shared" / "models" / "grconvnet3-cornell-rgbd-ch16.pt"
SPLIT_SHARES = (0.75, 0.10, 0.15)  # train, val (image split), test (held-out objects)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, required=True, help="data folder (train/, val/, test/, manifest.json); keep it outside git")
    parser.add_argument("--out", type=Path, help="weights file to train (metadata goes beside it as .json)")
    parser.add_argument("--epochs", type=arguments.count, default=12, help="training epochs (default 12)")
    parser.add_argument("--resume", action="store_true", help="continue the training checkpoint in --run-dir")
    parser.add_argument("--generate", type=arguments.count, metavar="N",
                        help="first render N labelled images into --data (75%% train, 10%% val, 15%% held-out-object test)")
    parser.add_argument("--world", choices=("plain", "randomised"), default="plain",
                        help="with --generate: randomised renders every scene in shape variants and in the world of its "
                             "seed (colours, textures, light, camera pose, depth faults: hardware/sim/randomised.py)")
    parser.add_argument("--objects", choices=("categories", "household"), default="categories",
                        help="with --generate: household gives every scene one of the household families as well "
                             "(mugs, bowls, open boxes, balls, flat, tall, tool-like); some families are held out for "
                             "the test split with dinosaur and mango (perception/training/grasp_data.py HELD_OUT_FAMILIES)")
    arguments.add_sharding(parser)
    parser.add_argument("--trials", type=arguments.integer(0, 10**6), default=0, metavar="N",
                        help="check N sampled labels by simulated pick trials (recorded in the manifest)")
    parser.add_argument("--seed", type=arguments.seed, default=0, help="seed of the data and of training (default 0)")
    parser.add_argument("--channel-size", type=arguments.integer(1, 256), default=8, help="GR-ConvNet channel size (default 8)")
    parser.add_argument("--batch-size", type=arguments.integer(1, 4096), default=4)
    parser.add_argument("--lr", type=arguments.learning_rate, default=1e-3)
    parser.add_argument("--threads", type=arguments.threads, default=1, help="torch CPU threads (default 1: fastest on a shared 2-core machine)")
    arguments.add_device(parser)
    parser.add_argument("--scale-jitter", type=arguments.number(0.0, 0.5), default=0.0, metavar="J",
                        help="pixel-scale augmentation: every sample shown at the training scale times a factor in "
                             "[1-J, 1+J] (default 0)")
    parser.add_argument("--init", type=Path, metavar="WEIGHTS",
                        help="start from these weights (fine-tuning) instead of a random initialisation")
    parser.add_argument("--extra-data", type=Path, nargs="+", default=[], metavar="DIR",
                        help="more data folders whose train and val images join --data's in training (the accuracy "
                             "table stays on --data's test and val images), e.g. the plain and the randomised sets")
    parser.add_argument("--run-dir", type=Path, help="checkpoint and per-epoch log folder (default DATA/runs)")
    parser.add_argument("--reference", type=Path, default=DEFAULT_REFERENCE,
                        help="checkpoint evaluated on the same held-out data for comparison (default: the shared Cornell GR-ConvNet)")
    parser.add_argument("--evaluate-only", action="store_true",
                        help="skip training: evaluate --out and the reference and rewrite the metadata")


def _command_line() -> str:
    return "executive " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def run(args: argparse.Namespace) -> int:
    from perception.errors import PerceptionError
    from hardware.sim.objects import FAMILIES
    from perception.training.grasp_data import (HELD_OUT_FAMILIES, GeneratorParams, generate_dataset, manifest_path,
                                                trial_check_labels)
    from perception.training.grasp_training import (
        Progress,
        TrainConfig,
        accuracy_table,
        format_table,
        train,
        sample_scale, weights_metadata,
    )

    if args.generate is None and args.out is None and not args.trials:
        raise UserError("nothing to do: give --generate N to render data, --trials N to check labels, and/or --out FILE to train")
    for folder in args.extra_data:
        if not (folder / "train").is_dir():
            raise UserError(f"--extra-data {folder}: no train/ folder there; render it with "
                            f"`executive train-grasp-net --generate N --data {folder}`")
    if args.init is not None and not args.init.is_file():
        raise UserError(f"--init {args.init}: no such weights file; give the weights to fine-tune, "
                        "e.g. perception/weights/grasp_net.pt")
    arguments.check_sharding(args)
    arguments.check_device(args)
    try:
        if args.generate is not None:
            if args.generate < 10:
                raise UserError(f"--generate {args.generate}: need at least 10 images for train/val/test splits")
            n_val = max(1, round(SPLIT_SHARES[1] * args.generate))
            n_test = max(1, round(SPLIT_SHARES[2] * args.generate))
            household = args.objects == "household"
            params = GeneratorParams(n_train=args.generate - n_val - n_test, n_val=n_val, n_test=n_test, seed=args.seed,
                                     world=args.world, targets=FAMILIES if household else (),
                                     held_out_categories=GeneratorParams.held_out_categories
                                     + (HELD_OUT_FAMILIES if household else ()))
            if args.ray:
                from executive.cluster import render_shards

                # A worker's current folder is not ours: it gets the folder whole.
                render_shards(args.ray, generate_dataset, args.data.resolve(), params,
                              make_progress=lambda shards: Progress(shards, "shards").update)
            bar = Progress(args.generate if args.shard[1] == 1 else args.generate // args.shard[1], "generate")
            result = generate_dataset(args.data, params, progress=lambda done, total: bar.update(done // args.shard[1]),
                                      shard=args.shard)
            print(f"wrote {args.data}: " + json.dumps(result["counts"]))
            if args.shard[1] == 1:
                manifest = json.loads(manifest_path(args.data).read_text())
                manifest["command"] = _command_line()
                manifest_path(args.data).write_text(json.dumps(manifest, indent=1))
        if args.trials:
            bar = Progress(args.trials, "trials")
            trial_check_labels(args.data, args.trials, seed=args.seed, progress=lambda done, total: bar.update(done))
        if args.out is None:
            return 0
        config = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, learning_rate=args.lr,
                             channel_size=args.channel_size, seed=args.seed, num_threads=args.threads,
                             device=args.device, scale_jitter=args.scale_jitter,
                             init=None if args.init is None else str(args.init),
                             extra_data=tuple(str(folder) for folder in args.extra_data))
        metadata_file = Path(args.out).with_suffix(".json")
        if args.evaluate_only:
            if not metadata_file.is_file():
                raise UserError(f"--evaluate-only: {metadata_file} is missing; train first")
            previous = json.loads(metadata_file.read_text())
            result = {"best_epoch": previous["training"]["best_epoch"], "history": previous["training"]["history"]}
            commands = previous["commands"]
        else:
            result = train(args.data, args.out, config, resume=args.resume, run_dir=args.run_dir)
            commands = [_command_line()]
        manifest_file = manifest_path(args.data)
        manifest = json.loads(manifest_file.read_text()) if manifest_file.is_file() else {}
        if manifest.get("command") and manifest["command"] not in commands:
            commands = [manifest["command"]] + commands
        scale = result.get("pixels_per_metre") or sample_scale(args.data, config)  # --evaluate-only: measured here
        table = accuracy_table(args.out, args.data, args.reference, pixels_per_metre=scale)
        print(format_table(table))
        metadata = weights_metadata(Path(args.out), config, result, table, manifest, commands, scale)
        metadata_file.write_text(json.dumps(metadata, indent=1) + "\n")
        print(f"wrote {args.out} and {metadata_file}")
    except PerceptionError as exc:
        raise UserError(str(exc)) from exc
    return 0

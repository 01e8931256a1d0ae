"""``executive train-detector``: render the detector's data set from the simulation and/or train the detector."""
from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from executive.errors import UserError

from executive import arguments

NAME = "train-detector"
HELP = "Render the category detector's training set from the simulation (--generate N) and/or train the detector on it."


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    if w % 32 or h % 32 or w <= 0 or h <= 0:
        raise argparse.ArgumentTypeError(f"input size {text} must be positive multiples of 32")
    return w, h


def _command_line() -> str:
    return "executive " + " ".join(shlex.quote(a) for a in sys.argv[1:])


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, nargs="+", required=True,
                        help="data set folder (written by --generate; keep it outside git); to train, several folders are combined")
    parser.add_argument("--out", type=Path, help="weights file to write (+ .json metadata, .ckpt checkpoint, .log.jsonl per-epoch log)")
    parser.add_argument("--generate", type=arguments.count, metavar="N", help="first render N images of --scenes into --data")
    parser.add_argument("--scenes", nargs="+", choices=("single", "cluttered", "stacked"), default=("cluttered", "stacked"),
                        help="with --generate: scene types, taken in turn (default cluttered stacked)")
    parser.add_argument("--per-category", action="store_true",
                        help="with --generate: image i holds category i mod 10 (in a stacked scene, on a support), as the evaluation's scenes do")
    parser.add_argument("--world", choices=("plain", "randomised"), default="plain",
                        help="with --generate: plain, or every image in its own randomised world (shape variants, "
                             "colours, textures, table, light, camera pose: hardware/sim/randomised.py) (default plain)")
    parser.add_argument("--height", action="store_true",
                        help="with --generate: also render each image's height channel (mm above the table, from the "
                             "noisy sensor depth); to train: a network that reads it (an RGB --init gains it with zero weights)")
    arguments.add_sharding(parser)
    parser.add_argument("--init", type=Path, metavar="WEIGHTS",
                        help="fine-tune these detector weights (pruned or not; their shapes and input size kept) instead of training a new network")
    parser.add_argument("--seed", type=arguments.seed, default=0, help="seed of the rendered data set and of training (default 0)")
    parser.add_argument("--epochs", type=arguments.count, default=40)
    parser.add_argument("--batch-size", type=arguments.integer(1, 4096), default=16)
    parser.add_argument("--lr", type=arguments.learning_rate, default=2e-3)
    parser.add_argument("--threads", type=arguments.threads, default=1, help="torch CPU threads (default 1: on a loaded shared CPU a second thread mostly waits)")
    arguments.add_device(parser)
    parser.add_argument("--input-size", type=_size, default=(256, 192), help="network input WIDTHxHEIGHT (default 256x192)")
    parser.add_argument("--resume", action="store_true", help="continue from the checkpoint next to --out")


def run(args: argparse.Namespace) -> int:
    from perception.detector import HEIGHT_CHANNEL, RGB_CHANNELS, DetectorConfig, DetectorNet, save_weights
    from perception.training.detector_data import RenderConfig, render_dataset
    from perception.training.detector_training import (
        TrainConfig, add_height_channel, combine_datasets, data_commands, evaluate, load_dataset, load_for_training, metadata_for,
        train,
    )
    from perception.errors import PerceptionError

    if args.generate is None and args.out is None:
        raise UserError("nothing to do: give --generate N to render a data set and/or --out FILE to train")
    arguments.check_sharding(args)
    arguments.check_device(args)
    if args.generate is not None:
        if args.generate < 10:
            raise UserError(f"--generate {args.generate}: need at least 10 images for a train/val/test split")
        if len(args.data) != 1:
            raise UserError("--generate renders into one --data folder; give one")
        config = RenderConfig(n_images=args.generate, seed=args.seed, scenes=tuple(args.scenes), per_category=args.per_category,
                              world=args.world, heights=args.height)
        if args.ray:
            from executive.cluster import render_shards

            render_shards(args.ray, render_dataset, args.data[0].resolve(), config)
        render_dataset(args.data[0], config, command=_command_line(), shard=args.shard)
    if args.out is None or args.shard != (0, 1):
        return 0

    out = Path(args.out)
    channels = RGB_CHANNELS + (HEIGHT_CHANNEL,) if args.height else RGB_CHANNELS
    net_config = DetectorConfig(input_size=args.input_size, channels=channels)
    try:
        if args.init is None:
            model = DetectorNet(net_config)
        else:
            model, init_metadata = load_for_training(args.init)
            init_channels = tuple(init_metadata.get("input_channels", RGB_CHANNELS))
            if args.height and init_channels == RGB_CHANNELS:
                add_height_channel(model)
            channels = channels if args.height else init_channels
            net_config = DetectorConfig(input_size=tuple(init_metadata["input_size"]), channels=channels)
        data = combine_datasets([load_dataset(folder, net_config.input_size, channels) for folder in args.data])
    except PerceptionError as exc:
        raise UserError(str(exc)) from exc
    train_config = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, seed=args.seed, threads=args.threads,
                               device=args.device)
    out.parent.mkdir(parents=True, exist_ok=True)
    log_file = out.with_suffix(".log.jsonl")
    if not args.resume and log_file.exists():
        log_file.unlink()
    ema_model, history = train(model, data, train_config, checkpoint=out.with_suffix(".ckpt"), resume=args.resume, log_file=log_file)
    metrics = {split: evaluate(ema_model, data, split) for split in ("val", "test")}
    print(f"test split ({metrics['test']['images']} images): mAP50 {metrics['test']['mAP50']:.3f}  mAP50-95 {metrics['test']['mAP50-95']:.3f}")
    for name, m in metrics["test"]["per_class"].items():
        print(f"  {name:10s} AP50 {m['AP50']:.3f}  AP50-95 {m['AP50-95']:.3f}  ({m['instances']} instances)")
    training = {**vars(train_config), "final_epoch": history[-1] if history else None}
    if args.init is None:
        extra = {"training": training, "metrics": metrics, "commands": data_commands(data) + [_command_line()]}
        metadata = metadata_for(ema_model, data, net_config, extra)
    else:  # the fine-tuned weights keep the history of the ones they started from (training, pruning)
        earlier = list(init_metadata.get("commands", []))
        commands = earlier + [c for c in data_commands(data) if c not in earlier] + [_command_line()]
        metadata = {**init_metadata, "input_channels": list(channels), "data": data.info,
                    "fine_tuning": {**training, "init": str(args.init)},
                    "metrics": metrics, "commands": commands}
    save_weights(ema_model, out, metadata)
    print(f"wrote {out} and {out.with_suffix('.json')}")
    return 0

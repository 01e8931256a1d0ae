"""``executive train-shapes``: render the shape classifier's crops from the simulation and/or train it."""
from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from executive import arguments
from executive.errors import UserError

NAME = "train-shapes"
HELP = ("Render the shape classifier's crops from simulated scenes (--generate N) and/or train the classifier "
        "that category mode uses to recognise objects by shape, whatever their colour.")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, nargs="+", required=True,
                        help="crops folder (written by --generate; keep it outside git); to train, several folders are combined")
    parser.add_argument("--out", type=Path, help="weights file to write (+ .json metadata)")
    parser.add_argument("--generate", type=arguments.count, metavar="N",
                        help="first render N scenes (3 in 4 randomised, 1 in 4 plain) into --data")
    parser.add_argument("--shard", type=arguments.shard, default=(0, 1), metavar="I/N",
                        help="with --generate: render only shard I of N (run N processes side by side)")
    parser.add_argument("--seed", type=arguments.seed, default=9,
                        help="scene seeds seed*100000+i (default 9: apart from every evaluation) and training seed")
    parser.add_argument("--epochs", type=arguments.count, default=30)
    parser.add_argument("--batch-size", type=arguments.integer(1, 4096), default=128)
    parser.add_argument("--lr", type=arguments.learning_rate, default=2e-3)
    parser.add_argument("--threads", type=arguments.threads, default=2, help="torch CPU threads (default 2)")
    arguments.add_device(parser)


def run(args: argparse.Namespace) -> int:
    if args.generate is None and args.out is None:
        raise UserError("nothing to do: give --generate N to render crops and/or --out FILE to train")
    arguments.check_device(args)
    import torch

    from perception.training.shape_training import ShapeTrainConfig, render_crops, train_and_save

    if args.generate is not None:
        if len(args.data) != 1:
            raise UserError("--generate renders into one --data folder; give one")
        render_crops(args.data[0], args.generate, seed=args.seed, shard=args.shard)
    if args.out is None:
        return 0
    torch.set_num_threads(args.threads)
    config = ShapeTrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, seed=args.seed, device=args.device)
    train_and_save(list(args.data), args.out, config, command="executive " + " ".join(shlex.quote(a) for a in sys.argv[1:]))
    return 0

"""``executive train-detector``: render the detector's data set from the simulation and/or train the detector."""
from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from executive.errors import UserError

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
    parser.add_argument("--data", type=Path, required=True, help="data set folder (written by --generate; keep it outside git)")
    parser.add_argument("--out", type=Path, help="weights file to write (+ .json metadata, .ckpt checkpoint, .log.jsonl per-epoch log)")
    parser.add_argument("--generate", type=int, metavar="N", help="first render N images of cluttered and stacked scenes into --data")
    parser.add_argument("--seed", type=int, default=0, help="seed of the rendered data set and of training (default 0)")
    parser.add_argument("--epochs", type=int, default=40)
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--lr", type=float, default=2e-3)
    parser.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1: on a loaded shared CPU a second thread mostly waits)")
    parser.add_argument("--input-size", type=_size, default=(256, 192), help="network input WIDTHxHEIGHT (default 256x192)")
    parser.add_argument("--resume", action="store_true", help="continue from the checkpoint next to --out")


def run(args: argparse.Namespace) -> int:
    from perception.detector import DetectorConfig, DetectorNet, save_weights
    from perception.detector_data import RenderConfig, render_dataset
    from perception.detector_training import TrainConfig, evaluate, load_dataset, metadata_for, train
    from perception.errors import PerceptionError

    if args.generate is None and args.out is None:
        raise UserError("nothing to do: give --generate N to render a data set and/or --out FILE to train")
    if args.generate is not None:
        if args.generate < 10:
            raise UserError(f"--generate {args.generate}: need at least 10 images for a train/val/test split")
        render_dataset(args.data, RenderConfig(n_images=args.generate, seed=args.seed), command=_command_line())
    if args.out is None:
        return 0

    out = Path(args.out)
    try:
        data = load_dataset(args.data, args.input_size)
    except PerceptionError as exc:
        raise UserError(str(exc)) from exc
    net_config = DetectorConfig(input_size=args.input_size)
    model = DetectorNet(net_config)
    train_config = TrainConfig(epochs=args.epochs, batch_size=args.batch_size, lr=args.lr, seed=args.seed, threads=args.threads)
    out.parent.mkdir(parents=True, exist_ok=True)
    log_file = out.with_suffix(".log.jsonl")
    if not args.resume and log_file.exists():
        log_file.unlink()
    ema_model, history = train(model, data, train_config, checkpoint=out.with_suffix(".ckpt"), resume=args.resume, log_file=log_file)
    metrics = {split: evaluate(ema_model, data, split) for split in ("val", "test")}
    print(f"test split ({metrics['test']['images']} images): mAP50 {metrics['test']['mAP50']:.3f}  mAP50-95 {metrics['test']['mAP50-95']:.3f}")
    for name, m in metrics["test"]["per_class"].items():
        print(f"  {name:10s} AP50 {m['AP50']:.3f}  AP50-95 {m['AP50-95']:.3f}  ({m['instances']} instances)")
    commands = [c for c in (data.info.get("command"), _command_line()) if c]
    extra = {"training": {**vars(train_config), "final_epoch": history[-1] if history else None}, "metrics": metrics, "commands": commands}
    save_weights(ema_model, out, metadata_for(ema_model, data, net_config, extra))
    print(f"wrote {out} and {out.with_suffix('.json')}")
    return 0

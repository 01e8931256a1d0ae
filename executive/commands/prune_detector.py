"""``executive prune-detector``: the paper's Algorithm 2 (stepwise structured pruning with rollback) on a trained detector."""
from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from executive.errors import UserError

from executive import arguments

NAME = "prune-detector"
HELP = "Structurally prune a trained category detector in K steps with fine-tuning and rollback; writes a Table-4 report."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--weights", type=Path, required=True, help="trained (unpruned) detector weights")
    parser.add_argument("--data", type=Path, required=True, help="the data set folder it was trained on")
    parser.add_argument("--out", type=Path, required=True, help="pruned weights to write (+ .json metadata and .report.md)")
    parser.add_argument("--ratio", type=arguments.number(0.0, 0.99), default=0.8, help="target fraction of channels removed (default 0.8)")
    parser.add_argument("--steps", type=arguments.integer(1, 100), default=4, help="K equal pruning steps (default 4)")
    parser.add_argument("--tolerance", type=arguments.number(0.0, 1.0), default=0.02, help="largest accepted val mAP50 drop (default 0.02)")
    parser.add_argument("--finetune-epochs", type=arguments.integer(0, 10000), default=5, help="fine-tuning epochs per step, doubled on rollback (default 5)")
    parser.add_argument("--finetune-limit", type=arguments.integer(0, 10000), default=20, help="no step fine-tunes longer than this (default 20)")
    parser.add_argument("--lr", type=arguments.learning_rate, default=1e-3)
    parser.add_argument("--threads", type=arguments.threads, default=1)
    arguments.add_device(parser)
    parser.add_argument("--seed", type=arguments.seed, default=0)


def run(args: argparse.Namespace) -> int:
    from perception.detector import RGB_CHANNELS, save_weights
    from perception.training.detector_training import TrainConfig, evaluate, load_dataset, load_for_training
    from perception.errors import PerceptionError
    from perception.training.pruning import PruneConfig, format_table, prune_detector

    if not 0.0 < args.ratio < 1.0:
        raise UserError(f"--ratio {args.ratio}: must be between 0 and 1 (fraction of channels removed)")
    if args.steps < 1 or args.finetune_epochs < 1 or args.finetune_limit < args.finetune_epochs:
        raise UserError("--steps and --finetune-epochs must be >= 1 and --finetune-limit >= --finetune-epochs")
    arguments.check_device(args)
    try:
        model, metadata = load_for_training(args.weights)
        data = load_dataset(args.data, tuple(metadata["input_size"]), tuple(metadata.get("input_channels", RGB_CHANNELS)))
    except PerceptionError as exc:
        raise UserError(str(exc)) from exc
    config = PruneConfig(ratio=args.ratio, steps=args.steps, tolerance=args.tolerance,
                         finetune_epochs=args.finetune_epochs, finetune_limit=args.finetune_limit)
    finetune = TrainConfig(lr=args.lr, threads=args.threads, seed=args.seed, warmup_epochs=0.5, device=args.device)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    log_file = out.with_suffix(".log.jsonl")
    if log_file.exists():
        log_file.unlink()
    pruned, rows = prune_detector(model, data, config, finetune, log_file=log_file)
    baseline = evaluate(model, data, "test")
    metrics = {split: evaluate(pruned, data, split) for split in ("val", "test")}
    table = format_table(rows)
    summary = (
        f"unpruned: {rows[0]['parameters']:,} parameters, test mAP50 {baseline['mAP50']:.3f}, mAP50-95 {baseline['mAP50-95']:.3f}\n"
        f"pruned:   {sum(p.numel() for p in pruned.parameters()):,} parameters, test mAP50 {metrics['test']['mAP50']:.3f}, "
        f"mAP50-95 {metrics['test']['mAP50-95']:.3f}"
    )
    print(table)
    print(summary)
    command = "executive " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    report = out.with_suffix(".report.md")
    report.parent.mkdir(parents=True, exist_ok=True)
    report.write_text(f"# Detector pruning (Algorithm 2)\n\n`{command}`\n\nmAP50 on the val split.\n\n{table}\n\n{summary}\n")
    pruned_meta = dict(metadata)
    pruned_meta["pruning"] = {"config": vars(config), "finetune": vars(finetune), "table": rows, "unpruned_test": baseline,
                              "unpruned_weights": str(args.weights)}
    pruned_meta["metrics"] = metrics
    pruned_meta["commands"] = list(metadata.get("commands", [])) + [command]
    save_weights(pruned, out, pruned_meta)
    print(f"wrote {out}, {out.with_suffix('.json')} and {report}")
    return 0

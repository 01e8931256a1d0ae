"""Argument types for the sub-commands: every number is checked (finite, in range) before anything runs.

argparse turns a refusal into one line and exit 2, like every other bad input.
"""
from __future__ import annotations

import argparse
import math
import re

MAX_SEED = 2**32 - 1  # numpy's and pybullet's seeds are 32-bit


def integer(low: int, high: int):
    """An argparse type: an integer in low..high."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be {low}..{high}, got {text}")
        return value

    parse.__name__ = "integer"
    return parse


def number(low: float, high: float, low_inclusive: bool = True):
    """An argparse type: a finite number in [low, high] (or (low, high] without ``low_inclusive``)."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        above_low = value >= low if low_inclusive else value > low
        if not (math.isfinite(value) and above_low and value <= high):
            bracket = "[" if low_inclusive else "("
            raise argparse.ArgumentTypeError(f"must be a finite number in {bracket}{low:g}, {high:g}], got {text}")
        return value

    parse.__name__ = "number"
    return parse


seed = integer(0, MAX_SEED)
count = integer(1, 10**9)  # trials, epochs, images: at least one
threads = integer(1, 256)
image_side = integer(16, 4096)  # pixels of a rendered image side
learning_rate = number(0.0, 10.0, low_inclusive=False)


def shard(text: str) -> tuple[int, int]:
    """An argparse type: ``I/N``, shard I of N (0 <= I < N) of a data generator."""
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected I/N (e.g. 0/2), got {text!r}") from None
    if not 0 <= i < n:
        raise argparse.ArgumentTypeError(f"shard {text}: need 0 <= I < N")
    return i, n


def add_sharding(parser: argparse.ArgumentParser) -> None:
    """``--shard I/N`` and ``--ray ADDRESS`` of a data generator's ``--generate N``."""
    parser.add_argument("--shard", type=shard, default=(0, 1), metavar="I/N",
                        help="with --generate: render only shard I of N (run N processes, then once without --shard)")
    parser.add_argument("--ray", metavar="ADDRESS",
                        help="with --generate: render one shard per CPU of a Ray cluster (local, auto, HOST:PORT or "
                             "ray://HOST:10001; --data must be a folder every node shares), then merge here "
                             "(pip install -e '.[cluster]'; docs/cluster.md)")


def device(text: str) -> str:
    """An argparse type: ``cpu``, ``cuda`` or ``cuda:N``, the torch device a training command runs on."""
    match = re.fullmatch(r"cpu|cuda(?::([0-9]+))?", text)
    if match is None:
        raise argparse.ArgumentTypeError(f"expected cpu, cuda or cuda:N, got {text!r}")
    return text if match[1] is None else f"cuda:{int(match[1])}"


def add_device(parser: argparse.ArgumentParser) -> None:
    """``--device`` of a training command (checked by :func:`check_device` before any data is read)."""
    parser.add_argument("--device", type=device, default="cpu", metavar="{cpu,cuda,cuda:N}",
                        help="torch device to train on (default cpu; the weights are always written for the CPU)")


def check_device(args: argparse.Namespace) -> None:
    """``--device cuda[:N]`` needs a GPU that torch sees: refused in one line before anything is read or trained."""
    if args.device == "cpu":
        return
    import torch

    from executive.errors import UserError

    visible = torch.cuda.device_count() if torch.cuda.is_available() else 0
    if not visible:
        if torch.version.cuda is None:
            raise UserError(f"--device {args.device}: no CUDA GPU is visible to torch (this torch "
                            f"{torch.__version__} is the CPU build): drop --device or install a CUDA build of torch")
        raise UserError(f"--device {args.device}: no CUDA GPU is visible to torch (built for CUDA {torch.version.cuda}): "
                        "drop --device or check the driver and CUDA_VISIBLE_DEVICES")
    _, _, index = args.device.partition(":")
    if index and int(index) >= visible:
        raise UserError(f"--device {args.device}: torch sees {visible} CUDA GPU{'s' if visible > 1 else ''} "
                        f"(cuda:0..cuda:{visible - 1})")


def check_sharding(args: argparse.Namespace) -> None:
    """``--ray`` renders the shards itself: it needs ``--generate`` and refuses ``--shard``."""
    from executive.errors import UserError

    if args.ray and (args.generate is None or args.shard != (0, 1)):
        raise UserError("--ray renders the shards of --generate N itself: give --generate, and no --shard")

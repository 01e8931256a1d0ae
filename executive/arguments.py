"""Argument types for the sub-commands: every number is checked (finite, in range) before anything runs.

argparse turns a refusal into one line and exit 2, like every other bad input.
"""
from __future__ import annotations

import argparse
import math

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

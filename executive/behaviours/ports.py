"""Port declarations with a valid range, so a tree file's value is checked when the file is loaded.

``NumberPort`` is py_trees' PortInformation plus ``low`` / ``high``: the tree
loader refuses a value outside them (and any value that is not finite) with
FILE:LINE, before anything moves, instead of the leaf failing mid-cycle.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from py_trees.ports import PortInformation


@dataclass(frozen=True)
class NumberPort(PortInformation):
    """An int or float input port whose value must lie in [low, high]."""

    low: float = -math.inf
    high: float = math.inf

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.default_value is not None and not self.low <= self.default_value <= self.high:
            raise ValueError(f"default {self.default_value} outside [{self.low}, {self.high}]")

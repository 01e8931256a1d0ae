"""Defaults shared by ``executive run``, the stack and the benchmark; import-light so ``--help`` stays instant."""
from pathlib import Path

# The default scene of `executive run`: the embedded scene file of hardware.sim (a banana, a box, a lemon,
# a bottle and a tape, apart on the table), so that a first `grasp banana` or a click has a target.
# Located without importing hardware.sim, which would load pybullet.
DEFAULT_SCENE = str(Path(__file__).resolve().parents[1] / "hardware" / "sim" / "default_scene.json")
DEFAULT_SEED = 0
DEFAULT_TICK_HZ = 30.0
# Ticks per second of robot time: at 1 Hz a tick is still short enough to act on a signal within a second,
# and beyond 1 kHz the tree's own overhead outgrows the physics it paces.
MIN_TICK_HZ, MAX_TICK_HZ = 1.0, 1000.0
# TCP clients (--listen): how many are served at once, and how long a silent one is kept.
DEFAULT_MAX_CLIENTS = 8
DEFAULT_IDLE_TIMEOUT_S = 300.0

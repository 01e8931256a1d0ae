"""Defaults shared by ``executive run``, the stack and the benchmark; import-light so ``--help`` stays instant."""
from pathlib import Path

# The default scene of `executive run`: the embedded scene file of hardware.sim (a banana, a box, a lemon,
# a bottle and a tape, apart on the table), so that a first `grasp banana` or a click has a target.
# Located without importing hardware.sim, which would load pybullet.
DEFAULT_SCENE = str(Path(__file__).resolve().parents[1] / "hardware" / "sim" / "default_scene.json")
DEFAULT_SEED = 0
DEFAULT_TICK_HZ = 30.0

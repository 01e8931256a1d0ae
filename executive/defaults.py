"""Defaults shared by ``executive run``, the stack and the benchmark; import-light so ``--help`` stays instant."""

# The default scene of `executive run`: a cluttered table holding most categories (two bananas, lemons,
# mangoes, a bottle and a horse), so that a first `grasp banana` or a click has a target.
DEFAULT_SCENE = "cluttered"
DEFAULT_SEED = 1
DEFAULT_TICK_HZ = 30.0

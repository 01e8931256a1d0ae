"""The perception benchmark's frames: the randomised world's scenes in turn, category mode's targets named."""
import numpy as np
import pytest

from hardware.sim.objects import CATEGORIES
from perception import bench
from perception.errors import PerceptionError, PerceptionReason


def test_randomised_frames_cycle_over_scenes_and_category_targets_leave_out_unnamed_distractors():
    every = bench._sim_frames(12, 0, "randomised")
    named = bench._sim_frames(12, 0, "randomised", named_only=True)
    assert len(every) == len(named) == 12
    assert "shape" in {category for *_, category in every}  # the randomised scenes hold random_urdfs distractors
    assert {category for *_, category in named} <= set(CATEGORIES)
    for frame, mask, (u, v), _ in every:
        assert mask.shape == frame.depth.shape and np.count_nonzero(mask) >= bench.MIN_TARGET_PX and mask[v, u]
    # Several scenes, each under its own drawn camera: the intrinsics differ between the first frame and the last.
    assert not np.allclose(every[0][0].K, every[-1][0].K)


def test_randomised_world_needs_the_simulation_and_unknown_worlds_are_refused():
    with pytest.raises(PerceptionError) as refused:
        bench.run(frames=2, source="synthetic", world="randomised")
    assert refused.value.reason == PerceptionReason.BAD_PARAMETERS and "source='sim'" in str(refused.value)
    with pytest.raises(PerceptionError) as unknown:
        bench.run(frames=2, world="mars")
    assert unknown.value.reason == PerceptionReason.BAD_PARAMETERS and "mars" in str(unknown.value)

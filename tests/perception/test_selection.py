"""perception.selection.tried_last: a retry tries a grasp that already failed last, not first."""
import math

from perception.selection import repeats, tried_last
from perception.types import Grasp2D


def _grasp(u, v, angle_deg, width=40.0, quality=0.9):
    return Grasp2D((u, v), math.radians(angle_deg), width, quality)


def test_a_candidate_that_repeats_a_failed_grasp_moves_to_the_end_and_the_others_keep_their_order():
    failed = [_grasp(100, 100, 10)]
    best, second, third = _grasp(104, 98, 25), _grasp(140, 100, 10), _grasp(100, 130, 80)
    assert tried_last([best, second, third], failed) == [second, third, best]
    assert tried_last([best, second, third], []) == [best, second, third]


def test_the_same_centre_across_the_axis_or_a_few_pixels_further_is_another_grasp():
    failed = [_grasp(100, 100, 0)]
    assert repeats(_grasp(100, 100, 179), failed)  # a half turn is the same grasp
    assert not repeats(_grasp(100, 100, 90), failed)
    assert not repeats(_grasp(113, 100, 0), failed)
    assert repeats(_grasp(108, 108, 15), failed)

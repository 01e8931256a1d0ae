"""benchmarks/finger_landings.py: a finger that comes down on the target before the gripper closes is seen."""
from __future__ import annotations

import torch

import executive.evaluation as evaluation
from tests.benchmarks import load_script


def test_a_finger_landing_on_the_target_is_told_from_a_grasp_whose_fingers_pass_it():
    script = load_script("finger_landings")
    threads = torch.get_num_threads()
    script._init()
    try:
        # Development scene of the random shapes in clutter: the first grasp's finger tip comes down on a
        # block of the shape and pushes it (about 50 N); the retry's fingers pass it and the shape is placed.
        trial = script._watched_trial(evaluation.TrialSpec(index=0, scene="cluttered", mode="click", category="shape",
                                                           correction=True, scene_seed=117000, click_seed=117000 * 7))
    finally:
        torch.set_num_threads(threads)
    first, second = trial["grasps"]
    assert first["force"] >= 20.0 and not first["held"]
    assert len(first["links"]) == 1 and len(first["finger_angles"]) == 2
    assert second["force"] < 1.0 and second["held"]
    assert trial["success"]

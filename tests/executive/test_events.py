"""Event records: a grasp's pixels and its base-frame pose describe the same grasp."""
from __future__ import annotations

import numpy as np

from executive.events import grasp_record
from perception.types import Grasp2D, GraspPose


def test_a_grasp_record_shows_the_image_grasp_the_pose_was_lifted_from():
    given = Grasp2D((100.0, 120.0), 0.3, 40.0, 0.8)
    whole_box = Grasp2D((110.0, 118.0), 1.2, 62.0, 0.8)  # what the lift executes instead
    replaced = grasp_record(given, GraspPose(np.eye(4), 0.07, None, whole_box))
    assert (replaced["pixels"]["u"], replaced["pixels"]["v"], replaced["pixels"]["width"]) == (110.0, 118.0, 62.0)
    assert replaced["base"]["opening"] == 0.07
    assert grasp_record(given, None)["pixels"]["u"] == 100.0  # not lifted: the grasp as given
    assert grasp_record(given, GraspPose(np.eye(4), 0.05))["pixels"]["angle"] == 0.3

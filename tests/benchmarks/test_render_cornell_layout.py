"""benchmarks/render_cornell_layout.py: a set that evaluate-grasps reads as Cornell, seen by a Kinect-like camera."""
from __future__ import annotations

import numpy as np
import pytest

from perception.training.datasets import open_dataset
from tests.benchmarks import load_script


def test_rendered_images_read_as_cornell_with_their_target_rectangles_at_the_kinect_scale(tmp_path):
    from perception.preprocess import table_pixels_per_metre

    script = load_script("render_cornell_layout")
    assert script.render_set(tmp_path, images=2, seed=3, rectangles=4, log=lambda line: None) == 2
    dataset = open_dataset(f"cornell:{tmp_path}")
    assert len(dataset) == 2
    K = np.array([[script.KINECT_FOCAL_PX, 0, 319.5], [0, script.KINECT_FOCAL_PX, 239.5], [0, 0, 1]])
    for i in range(2):
        sample = dataset[i]
        assert sample.rgb.shape == (480, 640, 3) and sample.depth.shape == (480, 640)
        assert 1 <= len(sample.rectangles) <= 4
        centre = np.vstack([r.points for r in sample.rectangles]).mean(axis=0)
        assert sample.depth[int(centre[1]), int(centre[0])] < np.median(sample.depth)  # on the object, above the table
        # What evaluate-grasps measures with Cornell's nominal intrinsics: the camera 0.6 m above the table.
        assert table_pixels_per_metre(sample.depth, K) == pytest.approx(script.KINECT_FOCAL_PX / script.HEIGHT_M, rel=0.03)


def test_rectangles_0_keeps_every_label_of_the_same_images(tmp_path):
    script = load_script("render_cornell_layout")
    assert script.render_set(tmp_path / "few", images=1, seed=3, rectangles=4, log=lambda line: None) == 1
    assert script.render_set(tmp_path / "all", images=1, seed=3, rectangles=0, log=lambda line: None) == 1
    few, every = open_dataset(f"cornell:{tmp_path / 'few'}")[0], open_dataset(f"cornell:{tmp_path / 'all'}")[0]
    assert np.array_equal(few.rgb, every.rgb)
    assert len(few.rectangles) == 4 and len(every.rectangles) > 8
    kept = {tuple(np.round(r.points, 3).ravel()) for r in every.rectangles}
    assert all(tuple(np.round(r.points, 3).ravel()) in kept for r in few.rectangles)  # the few are among them

"""Side walls: the walls the graph cut from an object's top are given back, and nothing of the table."""
from __future__ import annotations

import numpy as np

from perception.segmentation.growth import grow
from perception.segmentation.inputs import SegmentationParams
from perception.segmentation.region import Region
from perception.segmentation.scene import prepare
from perception.segmentation.walls import take_walls
from synthetic_rgbd import Solid, project, render

PARAMS = SegmentationParams()
# Off the optical axis, so that two of its sides face the camera; a lower red box stands 2 cm from it,
# with a visible wall of its own, as steep and lower than the green box's top: a wall, but not this box's.
BOX = Solid("box", (0.18, -0.56), 0.04, 0.03, 0.0, 0.08, (60, 160, 70))
NEIGHBOUR = Solid("box", (0.09, -0.56), 0.03, 0.03, 0.0, 0.04, (200, 40, 40))


def test_the_walls_under_the_tops_footprint_are_taken_back():
    frame, ids = render([BOX, NEIGHBOUR], seed=2)
    scene = prepare(frame, PARAMS)
    u, v = project(*BOX.centre, BOX.top)
    seed = (int(v) // PARAMS.scale, int(u) // PARAMS.scale)
    growth = grow(scene, int(scene.parts.labels[seed]), seed, PARAMS)
    top = Region(scene.parts.paint(growth.member).astype(bool), 0, 0)
    s = PARAMS.scale
    box = (ids == 0)[::s, ::s]
    walls = box & (np.abs(frame.depth - np.median(frame.depth[ids == 0])) > 0.01)[::s, ::s] & ~top.mask
    assert np.count_nonzero(walls) > 30, "the top must lack its walls for this test to mean anything"
    added = take_walls(scene, top, PARAMS).mask & ~top.mask
    assert np.count_nonzero(added & walls) >= 0.7 * np.count_nonzero(walls)
    assert np.count_nonzero(added & ~box) <= 0.02 * np.count_nonzero(added)
    assert not np.any(added & (ids == 1)[::s, ::s])

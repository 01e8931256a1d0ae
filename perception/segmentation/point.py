"""The point prompt: a click designates the object under it.

The click is brought to the working resolution and moved to the nearest object pixel within the
click radius (a click just beside a thin object still means it); the object is that pixel's part
grown into its object (``growth.object_at``), which for a click leaves out a look-alike lying beside
it. A click on a container's floor is widened to the whole container by the next stage
(``container.with_container``), kept apart because it needs the object first.
"""
from __future__ import annotations

import numpy as np

from perception.errors import PerceptionError, PerceptionReason
from perception.segmentation.growth import object_at
from perception.segmentation.inputs import PointPrompt, SegmentationParams
from perception.segmentation.region import Region
from perception.segmentation.scene import Scene


def point_region(scene: Scene, prompt: PointPrompt, params: SegmentationParams) -> Region:
    """The object of the clicked part (or of the nearest one within the click radius)."""
    s = scene.scale
    rows, cols = scene.foreground.shape
    j = min(int(prompt.u) // s, cols - 1)
    i = min(int(prompt.v) // s, rows - 1)
    seed = nearest_foreground(scene, i, j, params.click_radius)
    if seed is None:
        raise PerceptionError(
            PerceptionReason.NO_OBJECT_AT_POINT,
            f"click ({prompt.u:.0f}, {prompt.v:.0f}): nothing stands above the table there; click on an object",
        )
    return object_at(scene, int(scene.parts.labels[seed]), seed, params)


def nearest_foreground(scene: Scene, i: int, j: int, radius: int) -> tuple[int, int] | None:
    """The object pixel nearest to (i, j) within ``radius`` working px (a click just beside an object means it)."""
    i0, j0 = max(0, i - radius), max(0, j - radius)
    ii, jj = np.nonzero(scene.parts.labels[i0 : i + radius + 1, j0 : j + radius + 1] > 0)
    if ii.size == 0:
        return None
    k = int(np.argmin(np.hypot(ii + i0 - i, jj + j0 - j)))
    return int(ii[k] + i0), int(jj[k] + j0)

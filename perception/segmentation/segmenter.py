"""The segmenter: the stages in their order, from a frame and a prompt to the ``TargetMask``.

It holds nothing but its parameters; every stage is a function of the scene, the region and the
parameters, so that each can be tested on its own and one ``Segmenter`` can serve several threads.
"""
from __future__ import annotations

import numpy as np

from hardware.types import RGBDFrame
from perception.errors import PerceptionError, PerceptionReason
from perception.segmentation.box import box_iou, box_region, working_box
from perception.segmentation.container import with_container
from perception.segmentation.finishing import fill_holes, mask_score, to_camera_resolution, trim_to_foreground
from perception.segmentation.inputs import (
    BoxPrompt, PointPrompt, SegmentationParams, check_frame, check_params, check_prompt,
)
from perception.segmentation.point import point_region
from perception.segmentation.scene import prepare
from perception.types import TargetMask


class Segmenter:
    """Depth-and-colour promptable segmenter; holds its parameters.
    ``segment`` keeps no state between calls (safe to call from a worker thread)."""

    def __init__(self, params: SegmentationParams | None = None):
        self.params = params or SegmentationParams()
        check_params(self.params)

    def segment(self, frame: RGBDFrame, prompt: PointPrompt | BoxPrompt) -> TargetMask:
        """The mask of the object the prompt designates.

        Raises PerceptionError: ``bad_prompt`` (outside the image, empty box, unknown prompt type),
        ``bad_frame`` (malformed arrays), ``no_object_at_point`` (a click on the table or background),
        ``no_object_in_box`` (nothing above the table inside the box), ``no_plane`` (no support plane found).
        """
        p = self.params
        height, width = check_frame(frame)
        check_prompt(prompt, width, height)
        scene = prepare(frame, p)
        if isinstance(prompt, PointPrompt):
            region = with_container(scene, point_region(scene, prompt, p), p)
        else:
            region = box_region(scene, prompt, p)
        region = fill_holes(scene, region, p)
        score = mask_score(scene, region)
        if isinstance(prompt, BoxPrompt):
            score *= box_iou(region.bbox(), working_box(scene, prompt))
        mask = to_camera_resolution(region, height, width, p.scale)
        mask = trim_to_foreground(scene, frame, mask, p)
        kind = "point" if isinstance(prompt, PointPrompt) else "box"
        if not mask.any():  # a speck of a few working pixels that the camera's own depth puts on the table
            if kind == "point":
                raise PerceptionError(PerceptionReason.NO_OBJECT_AT_POINT, f"click ({prompt.u:.0f}, {prompt.v:.0f}): "
                                      "nothing stands above the table there; click on an object")
            raise PerceptionError(PerceptionReason.NO_OBJECT_IN_BOX, "nothing stands above the table in the box")
        return TargetMask(mask=mask, score=float(np.clip(score, 0.0, 1.0)), prompt=kind)


_default_segmenter: Segmenter | None = None


def segment(frame: RGBDFrame, prompt: PointPrompt | BoxPrompt) -> TargetMask:
    """The mask of the object the prompt designates, with default parameters (see Segmenter.segment)."""
    global _default_segmenter
    if _default_segmenter is None:
        _default_segmenter = Segmenter()
    return _default_segmenter.segment(frame, prompt)

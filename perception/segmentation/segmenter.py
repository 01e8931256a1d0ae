"""The segmenter: the stages in their order, from a frame and a prompt to the ``TargetMask``.

It holds nothing but its parameters; every stage is a function of the scene, the region and the
parameters, so that each can be tested on its own and one ``Segmenter`` can serve several threads.
"""
from __future__ import annotations

import cv2
import numpy as np

from hardware.types import RGBDFrame
from perception.errors import PerceptionError, PerceptionReason
from perception.segmentation.box import box_iou, box_region, working_box
from perception.segmentation.container import container_floor, with_container
from perception.segmentation.finishing import fill_holes, mask_score, to_camera_resolution, trim_to_foreground
from perception.segmentation.inputs import (
    BoxPrompt, PointPrompt, SegmentationParams, check_frame, check_params, check_prompt,
)
from perception.segmentation.point import point_region
from perception.segmentation.region import Region
from perception.segmentation.scene import prepare
from perception.types import TargetMask

# Working pixels from the foreground's edge that a seed of Segmenter.objects needs: thinner slivers are
# the outline's left-overs, not objects.
MIN_OBJECT_RADIUS = 2
# ...unless a thin piece of foreground that no mask took is this large (working pixels): a tape far from the
# camera is a ring narrower than a seed's radius. Tuned on eval_category_search's seeds 6000-6029 (15-60 alike).
MIN_THIN_OBJECT_AREA = 30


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
        return self._finished(scene, frame, region, prompt)

    def objects(self, frame: RGBDFrame) -> list[TargetMask]:
        """Every object in view, one mask each, largest first: the frame is prepared once and clicked,
        in turn, at the most interior foreground pixel that no mask holds yet (the way MobileSAMv2 prompts
        "segment everything"), then each thin piece of foreground left that is at least
        ``MIN_THIN_OBJECT_AREA`` large. Category mode reads the objects' shapes from these masks.

        Raises PerceptionError ``bad_frame`` or ``no_plane``; a table with nothing on it gives [].
        """
        p = self.params
        check_frame(frame)
        scene = prepare(frame, p)
        left = (scene.parts.labels > 0).astype(np.uint8)
        masks = []

        def take(i: int, j: int) -> TargetMask | None:
            prompt = PointPrompt(j * p.scale, i * p.scale)
            region = with_container(scene, point_region(scene, prompt, p), p)
            left[region.rows, region.cols][region.mask] = 0
            # A region that misses its own seed (the container rule gives the floor back) must not be found again.
            cv2.circle(left, (int(j), int(i)), MIN_OBJECT_RADIUS, 0, -1)
            try:
                return self._finished(scene, frame, region, prompt)
            except PerceptionError as exc:
                if exc.reason != PerceptionReason.NO_OBJECT_AT_POINT:
                    raise
                return None

        while True:
            inside = cv2.distanceTransform(left, cv2.DIST_L2, 3)
            i, j = np.unravel_index(int(np.argmax(inside)), inside.shape)
            if inside[i, j] < MIN_OBJECT_RADIUS:
                break
            if (mask := take(i, j)) is not None:
                masks.append(mask)
        _, pieces, stats, _ = cv2.connectedComponentsWithStats(left, connectivity=8)
        for k in np.flatnonzero(stats[1:, cv2.CC_STAT_AREA] >= MIN_THIN_OBJECT_AREA) + 1:
            u, v, width, height = stats[k, :4]
            rows, cols = slice(v, v + height), slice(u, u + width)
            piece = (pieces[rows, cols] == k) & (left[rows, cols] > 0)  # an earlier thin object may have taken some
            if np.count_nonzero(piece) < MIN_THIN_OBJECT_AREA:
                continue
            inside = cv2.distanceTransform(np.pad(piece, 1).astype(np.uint8), cv2.DIST_L2, 3)[1:-1, 1:-1]
            i, j = np.unravel_index(int(np.argmax(inside)), inside.shape)
            mask = take(v + i, u + j)
            # A seed on an object's left-over outline finds that object again.
            if mask is not None and all(np.count_nonzero(mask.mask & m.mask) < 0.5 * np.count_nonzero(mask.mask) for m in masks):
                masks.append(mask)
        return sorted(masks, key=lambda m: -int(m.mask.sum()))

    def _finished(self, scene, frame: RGBDFrame, region, prompt: PointPrompt | BoxPrompt) -> TargetMask:
        p = self.params
        height, width = frame.depth.shape[:2]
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
        floor = container_floor(scene, region, p)
        inside = None
        if floor.any():
            inside = mask & to_camera_resolution(Region(floor, region.i0, region.j0), height, width, p.scale)
        return TargetMask(mask=mask, score=float(np.clip(score, 0.0, 1.0)), prompt=kind,
                          inside=inside if inside is not None and inside.any() else None)


_default_segmenter: Segmenter | None = None


def _default() -> Segmenter:
    global _default_segmenter
    if _default_segmenter is None:
        _default_segmenter = Segmenter()
    return _default_segmenter


def segment(frame: RGBDFrame, prompt: PointPrompt | BoxPrompt) -> TargetMask:
    """The mask of the object the prompt designates, with default parameters (see Segmenter.segment)."""
    return _default().segment(frame, prompt)


def segment_objects(frame: RGBDFrame) -> list[TargetMask]:
    """Every object in view, with default parameters (see Segmenter.objects)."""
    return _default().objects(frame)

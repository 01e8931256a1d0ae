"""SelectTarget: the target's mask (click -> point prompt; category -> the detector's box where the object's shape
agrees, else the object of the category's shape: ``perception.category``) and its grasp candidates."""
from __future__ import annotations

import numpy as np
from py_trees.common import Status
from py_trees.ports import PortInformation

from executive.behaviours.base import StageBehaviour
from executive.behaviours.ports import NumberPort
from executive.errors import CycleReason
from executive.images import mask_outline
from executive.instructions import Instruction
from hardware.types import RGBDFrame
from perception.appearance import colour_match, colour_signature, same_colour
from perception.errors import PerceptionError, PerceptionReason
from perception.lift import pixels_for_distance
from perception.pixels import mask_pixels
from perception.preprocess import CropTransform
from perception.category import CategoryTarget, find_target, mask_box
from perception.detector import Detection
from perception.segmentation import PointPrompt
from perception.selection import LONG_MASK_END_DISCOUNT, select_grasps, tried_last
from perception.types import GraspMaps, TargetMask, TargetSighting

TARGET_CROP_MARGIN_PX = 8  # the target's outline needs context around it for the network's maps
MIN_FOLLOWED_AREA = 0.2  # of the pixels it had when last seen: a dropped object may lie on its side, but not vanish


def search_points(centre: tuple[float, float], radius_px: float, width: int, height: int, step_px: float = 4.0):
    """Pixels on rings around ``centre`` out to ``radius_px``, nearest first, inside the image."""
    u0, v0 = centre
    yield round(u0), round(v0)
    for ring in range(1, int(radius_px / step_px) + 1):
        r = ring * step_px
        count = max(8, int(2 * np.pi * r / step_px))
        for a in np.linspace(0.0, 2 * np.pi, count, endpoint=False):
            u, v = round(u0 + r * np.cos(a)), round(v0 + r * np.sin(a))
            if 0 <= u < width and 0 <= v < height:
                yield u, v


def looks_like(frame: RGBDFrame, mask: TargetMask, last_seen: TargetMask, last_colour: np.ndarray) -> bool:
    """``mask`` holds the object last seen as ``last_seen``, of ``last_colour``."""
    # A sliver of it (a leg beside something that hides the rest) gives no grasp worth a try.
    return (mask.mask.sum() >= MIN_FOLLOWED_AREA * last_seen.mask.sum()
            and same_colour(colour_signature(frame, mask.mask), last_colour))


class SelectTarget(StageBehaviour):
    """Outputs the target mask, up to ``k`` grasp candidates inside it (best first) and candidate index 0.

    Candidates that repeat a grasp which already failed in this cycle (``failed_grasps``) come last.

    Fails with the perception reason: ``no_object_at_point`` (a click on the
    table), ``target_not_found`` (category not detected), or
    ``no_grasp_in_mask`` (the network proposes nothing inside the mask).

    A retried attempt must follow the object the user pointed at, which a
    failed grasp may have dropped elsewhere or tipped over: when a click
    misses, or lands on an object of other colours (the one the target lay
    on), or a category is not found again, the target is looked for around
    where it was last seen (the previous mask's centroid, within
    ``search_radius_m``), nearest first, as the object of the colours it had
    (``seen_before``, which this leaf writes as ``seen``); when it is not
    there the cycle ends (``no_object_at_point``, ``target_not_found``) rather
    than grasp another object. A category is looked for by its shape first:
    the shape, not a remembered colour, is what the user named.
    """

    STAGE = "select_target"
    INPUT_PORTS = {
        "instruction": PortInformation(Instruction),
        "frame": PortInformation(RGBDFrame),
        "maps": PortInformation(GraspMaps),
        "failed_grasps": PortInformation(tuple, description="Grasp2D that failed in this cycle: tried last"),
        "seen_before": PortInformation(TargetSighting, description="where the target was last seen"),
        "k": NumberPort(int, description="grasp candidates to keep", default_value=5, low=1, high=50),
        "search_radius_m": NumberPort(
            float, description="on a retry, how far from its last place the target is looked for", default_value=0.25,
            low=0.0, high=1.0,
        ),
    }
    OUTPUT_PORTS = {
        "mask": PortInformation(TargetMask),
        "candidates": PortInformation(list, description="Grasp2D candidates inside the mask, best first"),
        "candidate_index": PortInformation(int, description="the candidate being tried"),
        "seen": PortInformation(TargetSighting, description="where the target is seen now"),
    }

    def initialise(self) -> None:
        seen = self.get_input("seen_before")
        self.start_work(
            self._select, self.get_input("instruction"), self.get_input("frame"), self.get_input("maps"),
            self.get_input("k"), seen.mask, seen.colour,
            list(self.get_input("failed_grasps")),
        )

    def _select(self, instruction: Instruction, frame: RGBDFrame, maps: GraspMaps, k: int, last_seen: TargetMask | None,
                last_colour: np.ndarray | None, failed: list):
        if instruction.op == "click":
            mask = self._clicked_target(instruction, frame, last_seen, last_colour)
            detection = None
        else:
            target = self._category_target(instruction, frame, last_seen, last_colour)
            mask, found = target.mask, target.detection
            detection = {"box": found.box, "category": found.category, "confidence": found.confidence, "found_by": target.found_by}
        candidates = tried_last(select_grasps(self._maps_covering(frame, maps, mask), mask, k=k,
                                             end_discount=LONG_MASK_END_DISCOUNT), failed)
        # The outline and the box go into the stage's end event, for the console's overlay.
        shown = {"outline": mask_outline(mask.mask), "detection": detection}
        sighting = TargetSighting(mask, colour_signature(frame, mask.mask)) if mask.mask.any() else TargetSighting()
        return mask, sighting, candidates, shown

    def _maps_covering(self, frame: RGBDFrame, maps: GraspMaps, mask: TargetMask) -> GraspMaps:
        """``maps`` when the network's view held the whole target, else the network again on a crop of the
        same size centred on the target: the centred view covers only the middle of the workspace."""
        crop = self.stack.grasp_net.default_crop(frame)
        vs, us = mask_pixels(mask.mask)
        rows, cols = crop.camera_slices
        margin = TARGET_CROP_MARGIN_PX
        if (us.min() - margin >= cols.start and us.max() + margin < cols.stop
                and vs.min() - margin >= rows.start and vs.max() + margin < rows.stop):
            return maps
        region = (us.min() - margin, vs.min() - margin, us.max() + margin, vs.max() + margin)
        target_crop = CropTransform.covering(region, (frame.height, frame.width), min_size=crop.size)
        return self.stack.grasp_net.predict(frame, target_crop)

    def _clicked_target(self, instruction: Instruction, frame: RGBDFrame, last_seen: TargetMask | None,
                        last_colour: np.ndarray | None) -> TargetMask:
        """The object under the click; on a retry (``last_seen``), the object of ``last_colour`` nearest to
        where it was last seen."""
        u, v = instruction.u, instruction.v
        try:
            mask = self.stack.segment(frame, PointPrompt(u, v))
        except PerceptionError as exc:
            if exc.reason != PerceptionReason.NO_OBJECT_AT_POINT or last_seen is None or last_colour is None:
                raise
            missed, rejected = exc, None
        else:
            if last_seen is None or last_colour is None or looks_like(frame, mask, last_seen, last_colour):
                return mask
            missed = PerceptionError(PerceptionReason.NO_OBJECT_AT_POINT, f"the object at ({u}, {v}) is not the one clicked before, "
                                                           "which has moved out of reach of the search: click it again")
            rejected = mask.mask.copy()
        return self._followed_target(frame, last_seen, last_colour, rejected, missed)

    def _category_target(self, instruction: Instruction, frame: RGBDFrame, last_seen: TargetMask | None,
                         last_colour: np.ndarray | None) -> CategoryTarget:
        """The object of the category's shape; on a retry where none is found, the object of ``last_colour``
        nearest to where the target was last seen."""
        try:
            return find_target(frame, instruction.category, self.stack.detector, self.stack.segment,
                               self.stack.segment_objects, self.stack.shapes)
        except PerceptionError as exc:
            if exc.reason != PerceptionReason.TARGET_NOT_FOUND or last_seen is None or last_colour is None:
                raise
            missed = exc
        mask = self._followed_target(frame, last_seen, last_colour, None, missed)
        return CategoryTarget(mask, Detection(mask_box(mask.mask), instruction.category, 0.0), "followed")

    def _followed_target(self, frame: RGBDFrame, last_seen: TargetMask, last_colour: np.ndarray,
                         rejected: np.ndarray | None, missed: PerceptionError) -> TargetMask:
        """The object of ``last_colour``, not in ``rejected`` (an object already refused, if any), nearest to where
        ``last_seen`` was; else ``missed`` is raised."""
        vs, us = np.nonzero(last_seen.mask)
        centre = (float(us.mean()), float(vs.mean()))
        radius_px = pixels_for_distance(frame, centre, self.get_input("search_radius_m"), last_seen)
        # Segmenting costs milliseconds a point: only pixels of the target's colours, and not of an object
        # already segmented and refused, are worth a try.
        worth_trying = colour_match(frame, last_colour)
        if rejected is not None:
            worth_trying &= ~rejected
        for su, sv in search_points(centre, radius_px, frame.width, frame.height):
            if not worth_trying[sv, su]:
                continue
            try:
                mask = self.stack.segment(frame, PointPrompt(su, sv))
            except PerceptionError as exc:
                if exc.reason != PerceptionReason.NO_OBJECT_AT_POINT:
                    raise
                continue
            if looks_like(frame, mask, last_seen, last_colour):
                return mask
            worth_trying &= ~mask.mask
        raise missed

    def update(self) -> Status:
        status, selected = self.poll_work()
        if status != Status.SUCCESS:
            return status
        mask, seen, candidates, shown = selected
        self.report(target=shown)
        self._set_output("seen", seen)  # also when it fails: a retry follows the target from here
        if not candidates:
            return self.fail(PerceptionReason.NO_GRASP_IN_MASK, "the grasp network proposes no grasp inside the target mask")
        self._set_output("mask", mask)
        self._set_output("candidates", list(candidates))
        self._set_output("candidate_index", 0)
        return Status.SUCCESS

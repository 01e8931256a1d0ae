"""Errors raised by perception, and the registry of its reason codes."""
from __future__ import annotations

from hardware.errors import CodedError, ReasonCode


class PerceptionReason(ReasonCode):
    """Why a perception step failed, and what the grasp correction did (``CorrectionResult.reason``)."""

    # In the cycle: what the tree's recoveries act on.
    NO_OBJECT_AT_POINT = "no_object_at_point", "a click landed on the table, not on an object"
    NO_OBJECT_IN_BOX = "no_object_in_box", "nothing stands above the table inside the detector's box"
    TARGET_NOT_FOUND = "target_not_found", "the detector finds no object of the named category"
    UNKNOWN_CATEGORY = "unknown_category", "the detector does not know the named category"
    BAD_PROMPT = "bad_prompt", "a click or box prompt lies outside the image or is malformed"
    NO_GRASP_IN_MASK = "no_grasp_in_mask", "the grasp network proposes no grasp inside the target mask"
    NO_DEPTH = "no_depth", "the depth image has no valid value where it is needed"
    NO_PLANE = "no_plane", "no table plane could be fitted to the depth image"
    FINGERS_BLOCKED = "fingers_blocked", "a finger would land on a neighbouring object"
    BAD_FRAME = "bad_frame", "an RGB-D frame is malformed (shapes, intrinsics, pose)"
    BAD_CROP = "bad_crop", "the network's input crop does not fit the image"
    BAD_MASK = "bad_mask", "a target mask is empty or of the wrong shape"
    BAD_GRASP = "bad_grasp", "a grasp is malformed (not finite, zero width)"
    BAD_PARAMETERS = "bad_parameters", "perception settings are malformed"
    # The grasp correction's outcomes (Algorithm 1): the first three correct, the others keep the raw grasp.
    CORRECTED = "corrected", "centre, angle and width taken from the mask"
    ANGLE_KEPT = "angle_kept", "centre and width corrected; the angle was beyond the threshold"
    ACROSS_BOX = "across_box", "an open box grasped across its narrow side through its middle"
    EMPTY_CROP = "empty_crop", "the mask has no pixel around the grasp"
    SLIVER = "sliver", "the mask around the grasp is too thin to correct with"
    CENTROID_IN_HOLE = "centroid_in_hole", "the mask's centroid lies in a hole (a ring)"
    CENTROID_IN_CONTAINER = "centroid_in_container", "the mask's centroid lies on a container's inside"
    AXIS_MISSES_HULL = "axis_misses_hull", "the corrected axis does not cross the object's hull"
    # Weights, data sets and training.
    MISSING_WEIGHTS = "missing_weights", "a weights file does not exist"
    BAD_WEIGHTS = "bad_weights", "a weights file is not one this network can load"
    BAD_CHECKPOINT = "bad_checkpoint", "a training checkpoint does not match its run"
    UNSAFE_CHECKPOINT = "unsafe_checkpoint", "a checkpoint holds objects that are not plain tensors"
    BAD_CAMERA = "bad_camera", "a camera set-up for rendering data is malformed"
    BAD_DATASET = "bad_dataset", "a data set folder is missing, incomplete or malformed"
    BAD_DATA = "bad_data", "a training sample is malformed"
    MISSING_DATA = "missing_data", "a data set split has no samples"
    BAD_SPLIT = "bad_split", "a data set split name or plan is malformed"
    BAD_GENERATOR = "bad_generator", "a data generator setting is malformed"
    NO_SIMULATION = "no_simulation", "simulated trial checks need a simulation that is not there"


class PerceptionError(CodedError):
    """A perception step failed or was given bad input (the message names the input)."""

    REASONS = PerceptionReason

"""What the segmenter is given, and the checks it makes on it: the two prompt types (a click, a
box), the tuning parameters, and the RGB-D frame.

Every malformed input fails here with the project's ``bad_prompt``, ``bad_frame`` or
``bad_parameters`` error, before any stage reads it: the stages then trust their arguments, and a
caller learns what it did wrong rather than meeting an index error deep in a stage. The structuring
element of ``SegmentationParams.gap`` is here too, beside its parameter, as two stages bridge that gap.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from hardware.types import RGBDFrame
from perception.errors import PerceptionError, PerceptionReason


@dataclass(frozen=True)
class PointPrompt:
    """A click on the camera image at pixel (u, v) = (column, row)."""

    u: float
    v: float


@dataclass(frozen=True)
class BoxPrompt:
    """A box on the camera image, corners (u0, v0) top-left and (u1, v1) bottom-right, in pixels.
    A box reaching past the image edge is clipped to the image; one entirely outside is a bad prompt.

    ``votes``, optional: (N, 3) rows (u, v, p), the probability p that the object at camera pixel (u, v) is
    the one boxed (a detector's cells: ``Detection.votes``). A detector's box is loose and often holds the
    object another lies on; with votes, of the objects that fit in the box the one they favour is taken,
    else the one that fits the box best.
    """

    u0: float
    v0: float
    u1: float
    v1: float
    votes: np.ndarray | None = field(default=None, compare=False, repr=False)


@dataclass(frozen=True)
class SegmentationParams:
    """Tuning of the depth-and-colour segmenter. Lengths in metres, pixels of the working image."""

    scale: int = 2  # camera pixels per working pixel along each axis
    foreground_height: float = 0.005  # above the plane: beyond the depth noise of the sensor
    hole_fill_radius: int = 2  # px: a missing depth reading is filled from the valid ones this close...
    hole_fill_readings: int = 3  # ...when at least this many are there
    hole_fill_spread: float = 0.02  # m ...and they lie on one surface (an edge's hole stays a hole)
    edge_height: float = 0.006  # height step between neighbouring working pixels that cuts the graph
    edge_colour: float = 40.0  # RGB distance (sum over channels, 0-255 units) between neighbours that cuts the graph
    crease_radius: int = 4  # working px: half the width of the creases looked for
    crease_depth: float = 0.006  # m a crease lies below the surfaces on both sides of it
    click_radius: int = 3  # a click this close (working px) to an object still selects it
    wall_reach: int = 12  # how far (working px) a visible side wall can extend from the object's top
    footprint_margin: float = 0.002  # m added around the footprint when taking side walls back
    wall_height_tolerance: float = 0.003  # m a wall pixel may exceed the region's highest point (noise)
    wall_slope: float = 0.003  # m per working px on both sides of a pixel: steep like a wall seen from above
    merge_chroma: float = 0.05  # chromaticity distance (r, g, b over their sum) within one object's parts
    merge_brightness: float = 2.5  # brightness ratio between one object's parts (shading of facets and walls)
    merge_step: float = 0.012  # m height step across a boundary still counted as continuous
    merge_rise: float = 0.018  # m a merged part may stand above the prompted part (more: an object on top)
    rise_continuity: float = 0.6  # boundary fraction without a step that lets a higher part join (a neck, a head)
    rise_max_area: int = 250  # working px: a larger higher part is the top of an object standing on this one
    merge_drop: float = 0.018  # m a large flat part may lie below it (more: the object underneath)
    merge_flat_area: int = 40  # working px: parts this large are surfaces, smaller ones walls and specks
    wall_fraction: float = 0.5  # share of steep pixels that makes a large part a wall
    print_share: float = 0.4  # of a part's outline along the object: a print on it (stripe, spot, label), joined
    print_continuity: float = 0.8  # boundary fraction without a step between the object and such a print
    print_relief: float = 0.003  # m a print's border rises or falls on average at most (it has no thickness)
    sheet_piece_area: int = 40  # working px: a smaller piece of the object's sheet (a texture's) joins along a smooth border
    occluder_height: float = 0.008  # m above the object: something standing on it; height tolerance of its pieces
    occluder_reach: int = 30  # working px around the object searched for its pieces beyond occluders
    occluder_rounds: int = 2  # searches for pieces beyond occluders (each may reveal more occluders)
    neck_radius: int = 3  # working px: objects touching over a narrower neck are split
    neck_min_area: int = 30  # working px a blob needs to count as an object of its own
    neck_min_fraction: float = 0.2  # and this share of the region
    ring_hole_fraction: float = 0.25  # of the smaller piece: table that two pieces close round makes them one ring
    gap: int = 2  # working px of background an object's pieces may be apart
    max_hole_area: int = 6  # working px; larger holes are real (a ring's inside, another object)
    raised_hole_fraction: float = 0.9  # of a hole's pixels above the table: the inside of a container, filled
    container_band: int = 2  # working px around a clicked region where the rim enclosing it is looked for
    container_enclosed: float = 0.85  # share of the region inside the rim object's outline: the region is its floor
    container_rise: float = 0.01  # m the rim stands above the floor at least
    container_chroma: float = 0.1  # chromaticity distance between a container's floor and its rim (shading, texture)
    box_candidates: int = 4  # objects compared with the box: those of the parts with most pixels in it
    box_part_inside: float = 0.8  # fraction of a part's pixels inside the box (with margin) to count as in it
    box_outside: float = 0.05  # share of an object's pixels beyond the box margin that disqualifies it
    box_min_fit: float = 0.08  # box IoU below which an object inside the box is a speck, not the boxed object
    box_margin: float = 0.1  # fraction of the box size a box-prompted mask may extend beyond the box
    box_vote_prior: float = 4.0  # votes of probability 0 added to each object's: a few cells do not outvote many
    plane: str = "auto"  # "auto": known table plane when it carries the scene, else fit; "known"; "fit"
    plane_min_support: float = 0.2  # fraction of pixels within plane_tolerance for the known plane to count
    plane_tolerance: float = 0.008  # m
    ransac_iterations: int = 64
    ransac_samples: int = 3000


PLANE_MODES = ("auto", "known", "fit")


def check_params(params: SegmentationParams) -> None:
    """Refuse parameters that no stage could work with (they are a caller's mistake, not a frame's)."""
    if params.plane not in PLANE_MODES:
        raise PerceptionError(
            PerceptionReason.BAD_PARAMETERS,
            f"SegmentationParams.plane={params.plane!r}: use one of {', '.join(PLANE_MODES)}",
        )
    if params.scale < 1:
        raise PerceptionError(
            PerceptionReason.BAD_PARAMETERS, f"SegmentationParams.scale={params.scale}: use an integer >= 1"
        )


def gap_kernel(params: SegmentationParams) -> np.ndarray:
    """The square that a dilation bridges ``params.gap`` working pixels of background with."""
    return cv2.getStructuringElement(cv2.MORPH_RECT, (2 * params.gap + 1,) * 2)


def check_frame(frame: RGBDFrame) -> tuple[int, int]:
    """The frame's (height, width) in camera pixels, once its arrays have the shapes and types the stages read."""
    rgb, depth = np.asarray(frame.rgb), np.asarray(frame.depth)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise PerceptionError(PerceptionReason.BAD_FRAME, f"frame.rgb has shape {rgb.shape} dtype {rgb.dtype}: expected HxWx3 uint8")
    if depth.shape != rgb.shape[:2]:
        raise PerceptionError(
            PerceptionReason.BAD_FRAME, f"frame.depth has shape {depth.shape}: expected {rgb.shape[:2]} like frame.rgb"
        )
    K = np.asarray(frame.K)
    if K.shape != (3, 3) or not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise PerceptionError(PerceptionReason.BAD_FRAME, "frame.K is not a 3x3 intrinsics matrix with positive focal lengths")
    return rgb.shape[0], rgb.shape[1]


def check_prompt(prompt, width: int, height: int) -> None:
    """Refuse a prompt that designates nothing on a ``width`` x ``height`` image, or is no prompt at all."""
    if isinstance(prompt, PointPrompt):
        u, v = prompt.u, prompt.v
        if not (np.isfinite(u) and np.isfinite(v) and 0 <= u < width and 0 <= v < height):
            raise PerceptionError(
                PerceptionReason.BAD_PROMPT, f"point prompt ({u}, {v}) is outside the {width}x{height} image: click inside it"
            )
        return
    if isinstance(prompt, BoxPrompt):
        corners = (prompt.u0, prompt.v0, prompt.u1, prompt.v1)
        if not all(np.isfinite(c) for c in corners):
            raise PerceptionError(PerceptionReason.BAD_PROMPT, f"box prompt {corners} has a non-finite corner")
        if prompt.u1 - prompt.u0 < 1 or prompt.v1 - prompt.v0 < 1:
            raise PerceptionError(
                PerceptionReason.BAD_PROMPT, f"box prompt {corners} is empty: give (u0, v0, u1, v1) with u1 > u0 and v1 > v0"
            )
        if prompt.u1 <= 0 or prompt.v1 <= 0 or prompt.u0 >= width or prompt.v0 >= height:
            raise PerceptionError(
                PerceptionReason.BAD_PROMPT, f"box prompt {corners} lies outside the {width}x{height} image: give a box on the image"
            )
        if prompt.votes is not None:
            votes = np.asarray(prompt.votes)
            if votes.ndim != 2 or votes.shape[1] != 3 or not np.all(np.isfinite(votes)):
                raise PerceptionError(
                    PerceptionReason.BAD_PROMPT, f"box prompt votes of shape {votes.shape}: give finite (N, 3) rows (u, v, probability)"
                )
        return
    raise PerceptionError(
        PerceptionReason.BAD_PROMPT, f"prompt of type {type(prompt).__name__}: give a PointPrompt(u, v) or BoxPrompt(u0, v0, u1, v1)"
    )

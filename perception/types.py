"""Data produced by perception. Pixels (u, v) = (column, row) of the camera image."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Grasp2D:
    """A parallel-jaw grasp in the image: centre (u, v) px, angle rad (image plane,
    from the +u axis towards +v, in (-pi/2, pi/2]), width = jaw opening px, quality in [0, 1]."""

    center: tuple[float, float]
    angle: float
    width: float
    quality: float


@dataclass(frozen=True)
class GraspMaps:
    """Per-pixel network output mapped back to camera pixels.

    quality, angle (rad), width (px) are HxW float32 arrays over the camera image
    (zero quality outside the network's crop).
    """

    quality: np.ndarray
    angle: np.ndarray
    width: np.ndarray


@dataclass(frozen=True)
class TargetMask:
    """The selected object's binary mask (HxW bool over the camera image) and its score in [0, 1].

    inside: the mask's pixels that are a container's inside (the floor of a cup, a bowl or an open box,
    enclosed by its rim and below it), HxW bool, or None when the object holds no such pixel.
    """

    mask: np.ndarray
    score: float
    prompt: str  # "point" or "box"
    inside: np.ndarray | None = None


@dataclass(frozen=True)
class TargetSighting:
    """Where a clicked target was last seen and what it looked like (perception.appearance's colour
    signature): what a retried click follows when the object has moved. ``TargetSighting()``: not seen."""

    mask: TargetMask | None = None
    colour: np.ndarray | None = None

    @property
    def seen(self) -> bool:
        return self.mask is not None and self.colour is not None


@dataclass(frozen=True)
class GraspPose:
    """A top-down grasp in the robot base frame.

    T_base_grasp: 4x4 pose of the tool centre point at the grasp: z axis of the
    pose is the approach direction (pointing down), x axis the closing direction
    of the fingers; position in metres. opening: jaw opening before closing, m.
    target_center: base-frame position of the target's centre (its mask's
    centroid), None without a mask; the place step puts this point, not the
    tool, over the drop zone, so a long object grasped at one end still lands in it.
    image_grasp: the image grasp this pose was lifted from; the lift's whole-box grasp, or the
    grasp turned clear of a neighbour, when it replaced the one it was given (perception.lift),
    None when not known.
    """

    T_base_grasp: np.ndarray
    opening: float
    target_center: np.ndarray | None = None
    image_grasp: Grasp2D | None = None

    @property
    def position(self) -> np.ndarray:
        return self.T_base_grasp[:3, 3]

    @property
    def yaw(self) -> float:
        """Angle of the closing axis about the base z axis, rad."""
        return float(np.arctan2(self.T_base_grasp[1, 0], self.T_base_grasp[0, 0]))


def executed_grasp(grasp: Grasp2D, pose: GraspPose | None) -> Grasp2D:
    """The image grasp the robot executes for ``grasp`` lifted to ``pose``: the lift's whole-box or turned grasp
    when it replaced ``grasp`` (``pose.image_grasp``), else ``grasp``."""
    return pose.image_grasp if pose is not None and pose.image_grasp is not None else grasp

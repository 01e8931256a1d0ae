"""Camera frame -> the grasp network's 4x224x224 input (depth, R, G, B), with an exact crop transform.

Normalisation follows the original GR-ConvNet code: depth in metres minus its
mean, clipped to [-1, 1]; RGB divided by 255 minus the mean over all pixels and
channels. Depth holes (0, NaN, inf) are filled with the nearest valid reading
before normalisation, so a hole never reads as "very close" to the network.

A network sees objects at the pixel scale it was trained at: ``table_pixels_per_metre``
measures a frame's scale so that the crop can be resized to the network's
(``GraspNetwork.default_crop``).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from perception.errors import PerceptionError, PerceptionReason
from perception.lift import pixel_ray_depth_at_height
from perception.segmentation.scene import known_plane

NET_INPUT_SIZE = 224


@dataclass(frozen=True)
class CropTransform:
    """A square camera-image crop resized to the network's input.

    The crop covers camera pixels u0 .. u0+size-1 (columns) and v0 .. v0+size-1
    (rows) of an image of ``image_shape`` (H, W) and is resized to
    ``out_size`` x ``out_size``. Pixel coordinates refer to pixel centres, so
    net pixel x maps to camera u = u0 + (x + 0.5) * size / out_size - 0.5; with
    size == out_size that is exactly u0 + x.
    """

    u0: int
    v0: int
    size: int
    out_size: int
    image_shape: tuple[int, int]

    def __post_init__(self):
        h, w = self.image_shape
        if self.size <= 0 or self.out_size <= 0:
            raise PerceptionError(PerceptionReason.BAD_CROP, f"crop size {self.size} -> {self.out_size} px must be positive")
        if self.u0 < 0 or self.v0 < 0 or self.u0 + self.size > w or self.v0 + self.size > h:
            raise PerceptionError(PerceptionReason.BAD_CROP, f"crop u {self.u0}..{self.u0 + self.size}, v {self.v0}..{self.v0 + self.size} "
                                              f"leaves the {w}x{h} image: use a smaller crop")

    @property
    def scale(self) -> float:
        """Net pixels per camera pixel."""
        return self.out_size / self.size

    @property
    def camera_slices(self) -> tuple[slice, slice]:
        """(rows, columns) of the camera image inside the crop."""
        return slice(self.v0, self.v0 + self.size), slice(self.u0, self.u0 + self.size)

    @classmethod
    def centered(cls, image_shape: tuple[int, int], crop_size: int = NET_INPUT_SIZE,
                 out_size: int = NET_INPUT_SIZE) -> "CropTransform":
        """A crop of ``crop_size`` camera px around the image centre."""
        h, w = image_shape
        return cls.around(((w - 1) / 2.0, (h - 1) / 2.0), image_shape, crop_size, out_size)

    @classmethod
    def around(cls, center_uv: tuple[float, float], image_shape: tuple[int, int], crop_size: int = NET_INPUT_SIZE,
               out_size: int = NET_INPUT_SIZE) -> "CropTransform":
        """A crop of ``crop_size`` camera px centred on ``center_uv``, shifted to stay inside the image."""
        h, w = image_shape
        size = int(crop_size)
        if size > min(h, w):
            raise PerceptionError(PerceptionReason.BAD_CROP, f"crop of {size} px does not fit the {w}x{h} image: use at most {min(h, w)}")
        u0 = int(np.clip(round(center_uv[0] - (size - 1) / 2.0), 0, w - size))
        v0 = int(np.clip(round(center_uv[1] - (size - 1) / 2.0), 0, h - size))
        return cls(u0, v0, size, int(out_size), (int(h), int(w)))

    @classmethod
    def covering(cls, region: tuple[float, float, float, float], image_shape: tuple[int, int],
                 out_size: int = NET_INPUT_SIZE, min_size: int = NET_INPUT_SIZE) -> "CropTransform":
        """The smallest square crop (at least ``min_size``) holding ``region`` = (u0, v0, u1, v1)."""
        h, w = image_shape
        u0, v0, u1, v1 = region
        size = int(min(max(min_size, np.ceil(u1 - u0 + 1), np.ceil(v1 - v0 + 1)), min(h, w)))
        return cls.around(((u0 + u1) / 2.0, (v0 + v1) / 2.0), image_shape, size, out_size)

    def net_to_camera(self, x, y):
        """Camera (u, v) of net pixel (x, y); works on scalars and arrays."""
        k = self.size / self.out_size
        return self.u0 + (np.asarray(x) + 0.5) * k - 0.5, self.v0 + (np.asarray(y) + 0.5) * k - 0.5

    def camera_to_net(self, u, v):
        """Net (x, y) of camera pixel (u, v); the inverse of net_to_camera."""
        s = self.scale
        return (np.asarray(u) - self.u0 + 0.5) * s - 0.5, (np.asarray(v) - self.v0 + 0.5) * s - 0.5

    def crop(self, image: np.ndarray, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
        """The crop of a camera-size image, resized to out_size (no copy when no resize is needed)."""
        rows, cols = self.camera_slices
        patch = image[rows, cols]
        if self.size == self.out_size:
            return patch
        if self.size > self.out_size and interpolation == cv2.INTER_LINEAR:
            interpolation = cv2.INTER_AREA  # downscaling: average instead of alias
        return cv2.resize(patch, (self.out_size, self.out_size), interpolation=interpolation)


def table_pixels_per_metre(depth: np.ndarray | None, K: np.ndarray, T_base_camera: np.ndarray | None = None) -> float:
    """Camera pixels per metre on the table where the optical axis meets it.

    The distance is that of the table plane (base z = 0) along the optical axis when the camera pose is
    known and looks down at it (``depth`` is then not read and may be None); otherwise (a dataset image
    without calibration) the median valid depth of the image's central square, which is mostly table.
    """
    K = np.asarray(K)
    focal = float(K[1, 1])
    T = known_plane(T_base_camera)
    if T is not None and T[2, 2] < -0.1:  # the optical axis (camera z) points down at the table
        return focal / pixel_ray_depth_at_height(K[0, 2], K[1, 2], 0.0, K, T)
    if depth is None:
        raise PerceptionError(PerceptionReason.NO_DEPTH, "the camera pose does not look down at the table: give the "
                                                         "depth image to measure the scale from")
    h, w = depth.shape
    side = min(h, w) // 2
    centre = depth[(h - side) // 2 : (h + side) // 2, (w - side) // 2 : (w + side) // 2]
    valid = centre[np.isfinite(centre) & (centre > 0)]
    if valid.size == 0:
        raise PerceptionError(PerceptionReason.NO_DEPTH, "no valid depth in the image centre to measure its scale: check the depth camera")
    return focal / float(np.median(valid))


def fill_depth_holes(depth: np.ndarray, source: str = "frame") -> np.ndarray:
    """``depth`` (float32, m) with every 0/NaN/inf pixel set to its nearest valid reading.

    Raises PerceptionError(PerceptionReason.NO_DEPTH) when no pixel is valid.
    """
    depth = np.asarray(depth, dtype=np.float32)
    valid = np.isfinite(depth) & (depth > 0)
    if valid.all():
        return depth
    if not valid.any():
        raise PerceptionError(PerceptionReason.NO_DEPTH, f"{source} has no valid depth reading (all 0 or NaN): check the depth camera")
    # Each valid pixel is a zero of the input and gets its own label; holes take the label of the nearest one.
    _, labels = cv2.distanceTransformWithLabels((~valid).astype(np.uint8), cv2.DIST_L2, 5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    value_of_label = np.zeros(int(labels.max()) + 1, dtype=np.float32)
    value_of_label[labels[valid]] = depth[valid]
    return value_of_label[labels]


def normalise_depth(depth: np.ndarray) -> np.ndarray:
    """Depth (m, holes filled) minus its mean, clipped to [-1, 1]."""
    return np.clip(depth - depth.mean(), -1.0, 1.0).astype(np.float32)


def normalise_rgb(rgb: np.ndarray) -> np.ndarray:
    """3xHxW float32: RGB / 255 minus the mean over all pixels and channels."""
    x = rgb.astype(np.float32) * (1.0 / 255.0)
    x -= x.mean()
    return np.ascontiguousarray(x.transpose(2, 0, 1))


def preprocess(rgb: np.ndarray, depth: np.ndarray, crop: CropTransform) -> np.ndarray:
    """The network input, 4 x out_size x out_size float32: depth, R, G, B normalised as in GR-ConvNet."""
    if rgb.ndim != 3 or rgb.shape[2] != 3 or depth.shape != rgb.shape[:2]:
        raise PerceptionError(PerceptionReason.BAD_FRAME, f"frame has rgb {rgb.shape} and depth {depth.shape}: expected HxWx3 and HxW")
    if tuple(depth.shape) != tuple(crop.image_shape):
        raise PerceptionError(PerceptionReason.BAD_CROP, f"crop was made for a {crop.image_shape} image, frame is {depth.shape}")
    rows, cols = crop.camera_slices
    region = f"depth inside the network crop (u {crop.u0}..{crop.u0 + crop.size - 1}, v {crop.v0}..{crop.v0 + crop.size - 1})"
    depth_patch = fill_depth_holes(depth[rows, cols], source=region)
    if crop.size != crop.out_size:
        interpolation = cv2.INTER_AREA if crop.size > crop.out_size else cv2.INTER_LINEAR
        depth_patch = cv2.resize(depth_patch, (crop.out_size, crop.out_size), interpolation=interpolation)
    x = np.empty((4, crop.out_size, crop.out_size), dtype=np.float32)
    x[0] = normalise_depth(depth_patch)
    x[1:] = normalise_rgb(crop.crop(rgb))
    return x

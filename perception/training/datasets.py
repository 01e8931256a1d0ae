"""Readers for the Cornell and Jacquard grasp datasets, and image-wise / object-wise splits.

Cornell (any folder depth below the root):
  ``pcdXXXXr.png`` RGB 640x480; ``pcdXXXXcpos.txt`` positive rectangles, 4 lines
  of "x y" (column, row) per rectangle, edge 0->1 along the grasp axis; a
  rectangle with a NaN coordinate is skipped (as the original loaders do).
  Depth: ``pcdXXXXd.tiff`` (float metres, the GR-ConvNet conversion) when
  present, else the point cloud ``pcdXXXX.txt`` (PCD v.7 ASCII, fields
  x y z rgb index; the pixel's depth is the point's distance
  sqrt(x^2 + y^2 + z^2), pixel row = index // 640, column = index % 640; pixels
  without a point are holes, filled by the pre-processing). Cornell files name
  no object: an object-wise split reads ``object_ids.txt`` in the root, one
  "pcdXXXX OBJECT" line per image.

Jacquard (``<scene>_<object>_*`` files, usually one folder per object):
  ``*_RGB.png``, ``*_perfect_depth.tiff`` (float metres), ``*_mask.png``,
  ``*_grasps.txt`` with one "x;y;theta;w;h" grasp per line in pixels of the
  1024x1024 image, theta in degrees from +u towards +v (the GR-ConvNet loader
  negates it into its y-up convention), w the opening and h the jaw size.
  The object id is the part of the name after the first underscore.

Splits (as the GR-ConvNet training scripts with --ds-shuffle): image-wise
takes a seeded random 10% of the images as the test set; object-wise a seeded
random 10% of the objects, so no test object is seen in training.
"""
from __future__ import annotations

import math
import re
from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from perception.errors import PerceptionError, PerceptionReason
from perception.metric import GraspRectangle

CORNELL_SHAPE = (480, 640)
SPLITS = ("image", "object")
DEFAULT_SPLIT_SEED = 123  # GR-ConvNet's default --random-seed


@dataclass(frozen=True)
class GraspSample:
    """One labelled image: rgb HxWx3 uint8 (RGB order), depth HxW float32 m (0 = hole),
    positive grasp rectangles, and the object's mask where the dataset has one."""

    name: str
    object_id: str
    rgb: np.ndarray
    depth: np.ndarray
    rectangles: list[GraspRectangle]
    mask: np.ndarray | None


def _bad(path: Path, line_no: int, what: str) -> PerceptionError:
    return PerceptionError(PerceptionReason.BAD_DATASET, f"{path}:{line_no}: {what}")


def read_cornell_rectangles(path: str | Path) -> list[GraspRectangle]:
    """The rectangles of a ``pcdXXXXcpos.txt`` file (rectangles with NaN corners skipped)."""
    path = Path(path)
    rects: list[GraspRectangle] = []
    corners: list[tuple[float, float]] = []
    line_no = 0
    for line_no, line in enumerate(path.read_text().splitlines(), start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) != 2:
            raise _bad(path, line_no, f"expected 'x y', got {line.strip()!r}")
        try:
            corners.append((float(fields[0]), float(fields[1])))
        except ValueError:
            raise _bad(path, line_no, f"expected two numbers 'x y', got {line.strip()!r}") from None
        if len(corners) == 4:
            points = np.array(corners)
            if np.isfinite(points).all():
                rects.append(GraspRectangle(points))
            corners = []
    if corners:
        raise _bad(path, line_no, f"file ends inside a rectangle ({len(corners)} of 4 corners)")
    return rects


def read_jacquard_grasps(path: str | Path) -> list[GraspRectangle]:
    """The rectangles of a Jacquard ``*_grasps.txt`` file."""
    path = Path(path)
    rects: list[GraspRectangle] = []
    for line_no, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        fields = line.strip().split(";")
        try:
            x, y, theta, w, h = (float(f) for f in fields)
        except ValueError:
            raise _bad(path, line_no, f"expected 'x;y;theta;w;h' numbers, got {line.strip()!r}") from None
        if not all(math.isfinite(v) for v in (x, y, theta, w, h)) or w < 0 or h < 0:
            raise _bad(path, line_no, f"grasp values must be finite with w, h >= 0, got {line.strip()!r}")
        rects.append(GraspRectangle.from_center((x, y), math.radians(theta), w, h))
    return rects


def read_cornell_point_cloud_depth(path: str | Path, shape: tuple[int, int] = CORNELL_SHAPE) -> np.ndarray:
    """Depth image (m) from a Cornell ``pcdXXXX.txt`` point cloud: each point's distance at its pixel index."""
    path = Path(path)
    lines = path.read_text().splitlines()
    start = next((i + 1 for i, line in enumerate(lines[:20]) if line.upper().startswith("DATA")), None)
    if start is None:
        raise _bad(path, 1, "no 'DATA ascii' line in the PCD header")
    depth = np.zeros(shape[0] * shape[1], dtype=np.float32)
    for offset, line in enumerate(lines[start:], start=start + 1):
        fields = line.split()
        if not fields:
            continue
        try:
            x, y, z = float(fields[0]), float(fields[1]), float(fields[2])
            index = int(fields[4])
        except (ValueError, IndexError):
            raise _bad(path, offset, f"expected 'x y z rgb index', got {line.strip()[:60]!r}") from None
        if not 0 <= index < depth.size:
            raise _bad(path, offset, f"pixel index {index} is outside the {shape[1]}x{shape[0]} image")
        depth[index] = math.sqrt(x * x + y * y + z * z)
    return depth.reshape(shape)


def _read_image(path: Path, flags: int) -> np.ndarray:
    if not path.is_file():
        raise PerceptionError(PerceptionReason.BAD_DATASET, f"{path} is missing: every grasp file needs its image files beside it")
    image = cv2.imread(str(path), flags)
    if image is None:
        raise PerceptionError(PerceptionReason.BAD_DATASET, f"{path} is not a readable image")
    return image


def _read_rgb(path: Path) -> np.ndarray:
    return cv2.cvtColor(_read_image(path, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


def _read_depth_tiff(path: Path) -> np.ndarray:
    depth = _read_image(path, cv2.IMREAD_UNCHANGED)
    if depth.ndim != 2:
        raise PerceptionError(PerceptionReason.BAD_DATASET, f"{path} is not a single-channel depth image")
    return depth.astype(np.float32)


class GraspDataset(ABC):
    """An indexed dataset folder; samples are read from disk on access."""

    kind = ""
    pattern = ""  # glob of the one grasp-label file per image

    def __init__(self, root: str | Path):
        self.root = Path(root)
        if not self.root.is_dir():
            raise PerceptionError(PerceptionReason.BAD_DATASET, f"{self.root} is not a folder: pass the {self.kind} dataset root")
        self.grasp_files = sorted(self._find())
        if not self.grasp_files:
            raise PerceptionError(PerceptionReason.BAD_DATASET, f"{self.root} holds no {self.kind} files ({self.pattern}): "
                                                 f"pass the folder of the {self.kind} dataset")

    def _find(self):
        return self.root.rglob(self.pattern)

    def __len__(self) -> int:
        return len(self.grasp_files)

    @abstractmethod
    def name(self, i: int) -> str:
        """The image's name (file prefix)."""

    @abstractmethod
    def object_id(self, i: int) -> str:
        """The object the image shows (for object-wise splits)."""

    @abstractmethod
    def __getitem__(self, i: int) -> GraspSample:
        """The i-th sample, read from disk."""


class CornellDataset(GraspDataset):
    kind = "Cornell"
    pattern = "pcd*cpos.txt"

    def __init__(self, root: str | Path):
        super().__init__(root)
        self._objects: dict[str, str] | None = None

    def _prefix(self, i: int) -> Path:
        f = self.grasp_files[i]
        return f.with_name(f.name[: -len("cpos.txt")])

    def name(self, i: int) -> str:
        return self._prefix(i).name

    def object_id(self, i: int) -> str:
        if self._objects is None:
            self._objects = self._read_object_ids()
        name = self.name(i)
        if name not in self._objects:
            raise PerceptionError(PerceptionReason.BAD_DATASET, f"{self.root / 'object_ids.txt'} names no object for {name}")
        return self._objects[name]

    def _read_object_ids(self) -> dict[str, str]:
        path = self.root / "object_ids.txt"
        if not path.is_file():
            raise PerceptionError(PerceptionReason.BAD_DATASET, f"Cornell files name no object: an object-wise split needs {path} "
                                                 "with one 'pcdXXXX OBJECT' line per image (or use --split image)")
        ids = {}
        for line_no, line in enumerate(path.read_text().splitlines(), start=1):
            fields = line.split()
            if not fields:
                continue
            if len(fields) < 2:
                raise _bad(path, line_no, f"expected 'pcdXXXX OBJECT', got {line.strip()!r}")
            ids[fields[0]] = fields[1]
        return ids

    def __getitem__(self, i: int) -> GraspSample:
        prefix = self._prefix(i)
        rgb = _read_rgb(prefix.with_name(prefix.name + "r.png"))
        tiff = prefix.with_name(prefix.name + "d.tiff")
        cloud = prefix.with_name(prefix.name + ".txt")
        if tiff.is_file():
            depth = _read_depth_tiff(tiff)
        elif cloud.is_file():
            depth = read_cornell_point_cloud_depth(cloud, rgb.shape[:2])
        else:
            raise PerceptionError(PerceptionReason.BAD_DATASET, f"{prefix}: no depth ({tiff.name} or {cloud.name}) beside {prefix.name}cpos.txt")
        if depth.shape != rgb.shape[:2]:
            raise PerceptionError(PerceptionReason.BAD_DATASET, f"{prefix}: depth {depth.shape} and RGB {rgb.shape[:2]} differ in size")
        object_id = self.object_id(i) if (self.root / "object_ids.txt").is_file() else prefix.name
        return GraspSample(prefix.name, object_id, rgb, depth, read_cornell_rectangles(self.grasp_files[i]), None)


class JacquardDataset(GraspDataset):
    kind = "Jacquard"
    pattern = "*_grasps.txt"

    def _prefix(self, i: int) -> str:
        return str(self.grasp_files[i])[: -len("grasps.txt")]

    def name(self, i: int) -> str:
        return Path(self._prefix(i)).name.rstrip("_")

    def object_id(self, i: int) -> str:
        name = self.name(i)
        return name.split("_", 1)[1] if "_" in name else self.grasp_files[i].parent.name

    def __getitem__(self, i: int) -> GraspSample:
        prefix = self._prefix(i)
        rgb = _read_rgb(Path(prefix + "RGB.png"))
        depth = _read_depth_tiff(Path(prefix + "perfect_depth.tiff"))
        mask = _read_image(Path(prefix + "mask.png"), cv2.IMREAD_GRAYSCALE) > 0
        if depth.shape != rgb.shape[:2] or mask.shape != rgb.shape[:2]:
            raise PerceptionError(PerceptionReason.BAD_DATASET, f"{prefix}*: RGB {rgb.shape[:2]}, depth {depth.shape} and mask "
                                                 f"{mask.shape} differ in size")
        return GraspSample(self.name(i), self.object_id(i), rgb, depth, read_jacquard_grasps(self.grasp_files[i]), mask)


_READERS = {"cornell": CornellDataset, "jacquard": JacquardDataset}
_SPEC = re.compile(r"^(?P<kind>[a-zA-Z]+):(?P<path>.+)$")


def open_dataset(spec: str) -> GraspDataset:
    """A dataset from "cornell:PATH" or "jacquard:PATH"."""
    match = _SPEC.match(spec or "")
    if not match or match["kind"].lower() not in _READERS:
        raise PerceptionError(PerceptionReason.BAD_DATASET, f"dataset {spec!r}: use cornell:PATH or jacquard:PATH")
    return _READERS[match["kind"].lower()](Path(match["path"]).expanduser())


def split_indices(dataset: GraspDataset, mode: str = "image", test_fraction: float = 0.1,
                  seed: int = DEFAULT_SPLIT_SEED) -> tuple[list[int], list[int]]:
    """(train, test) sample indices: image-wise or object-wise, seeded, at least one test sample."""
    if mode not in SPLITS:
        raise PerceptionError(PerceptionReason.BAD_SPLIT, f"split {mode!r}: use one of {', '.join(SPLITS)}")
    rng = np.random.default_rng(seed)
    n = len(dataset)
    if mode == "image":
        order = rng.permutation(n)
        n_test = max(1, int(round(test_fraction * n)))
        test = sorted(int(i) for i in order[:n_test])
    else:
        objects = sorted({dataset.object_id(i) for i in range(n)})
        order = rng.permutation(len(objects))
        n_test = max(1, int(round(test_fraction * len(objects))))
        test_objects = {objects[j] for j in order[:n_test]}
        test = [i for i in range(n) if dataset.object_id(i) in test_objects]
    test_set = set(test)
    return [i for i in range(n) if i not in test_set], test

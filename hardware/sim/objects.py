"""The paper's ten object categories and seven household families, built procedurally from primitives,
plus pybullet's random shapes.

The families (``FAMILIES``: mugs with handles, bowls, open boxes, balls of 3-7 cm,
thin flat objects, tall upright objects, tools with handles) are no detector's
classes: they are the unknown objects click mode is for.

Each category is a list of convex parts (boxes, cylinders, capsules, spheres,
ellipsoids) fused into one rigid body, so legs, tails, heads and curves make
the toy figures irregular the way real toys are. Sizes are plausible at scale
1 (largest extent about 8-13 cm) and every object's narrow side fits the
gripper's 12 cm opening with room to spare (<= about 7 cm). Masses are scaled
with the cube of the scale. The body's origin is the parts' volume centroid, so
an object's pose is its centre of mass.
"""
from __future__ import annotations

import atexit
import math
import shutil
import tempfile
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import pybullet
import pybullet_data

from hardware.errors import SceneError

CATEGORIES = ("horse", "crocodile", "turtle", "dinosaur", "banana", "mango", "lemon", "tape", "bottle", "box")
FAMILIES = ("mug", "bowl", "open_box", "ball", "flat", "tall", "tool")
SHAPE = "shape"  # category label of objects no detector knows (random shapes, user meshes / URDFs)
PYBULLET_DATA_PREFIX = "pybullet_data:"
RANDOM_SHAPE_COUNT = 1000  # pybullet_data/random_urdfs/000 ... 999


@dataclass(frozen=True)
class Part:
    """One convex piece of an object, in the object's model frame (x forward / long axis, z up, z = 0 the resting plane).

    kind: box (size = half extents), cylinder / capsule (size = radius, length of the
    straight part; axis = local z), sphere (size = radius), ellipsoid (size = semi-axes).
    """

    kind: str
    size: tuple[float, ...]
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def volume(self) -> float:
        s = self.size
        if self.kind == "box":
            return 8.0 * s[0] * s[1] * s[2]
        if self.kind == "cylinder":
            return math.pi * s[0] ** 2 * s[1]
        if self.kind == "capsule":
            return math.pi * s[0] ** 2 * s[1] + 4.0 / 3.0 * math.pi * s[0] ** 3
        if self.kind == "sphere":
            return 4.0 / 3.0 * math.pi * s[0] ** 3
        return 4.0 / 3.0 * math.pi * s[0] * s[1] * s[2]


@dataclass(frozen=True)
class ObjectModel:
    parts: tuple[Part, ...]
    mass: float  # kg at scale 1
    rgba: tuple[float, float, float, float]
    scale_range: tuple[float, float]  # scales the scene sampler draws from
    visual_parts: tuple[Part, ...] | None = None  # finer looks than the collision parts, where contacts are costly


HALF_PI = math.pi / 2.0
ALONG_X = (0.0, HALF_PI, 0.0)  # turns a cylinder's z axis onto x


def _legs(x: float, y: float, radius: float, length: float) -> list[Part]:
    return [Part("cylinder", (radius, length), (sx * x, sy * y, length / 2.0)) for sx in (1, -1) for sy in (1, -1)]


def _horse() -> list[Part]:
    return [
        Part("capsule", (0.016, 0.045), (0.0, 0.0, 0.049), ALONG_X),
        *_legs(0.024, 0.009, 0.005, 0.036),
        Part("cylinder", (0.008, 0.035), (0.038, 0.0, 0.072), (0.0, 0.6, 0.0)),
        Part("box", (0.016, 0.007, 0.008), (0.056, 0.0, 0.090), (0.0, 0.5, 0.0)),
        Part("cylinder", (0.003, 0.030), (-0.048, 0.0, 0.045), (0.0, -0.5, 0.0)),
    ]


def _crocodile() -> list[Part]:
    return [
        Part("box", (0.026, 0.015, 0.009), (0.0, 0.0, 0.013)),
        Part("box", (0.016, 0.010, 0.006), (0.040, 0.0, 0.010)),
        Part("sphere", (0.004,), (0.026, 0.007, 0.022)),
        Part("sphere", (0.004,), (0.026, -0.007, 0.022)),
        Part("box", (0.016, 0.009, 0.006), (-0.040, 0.0, 0.010)),
        Part("box", (0.008, 0.005, 0.004), (-0.062, 0.0, 0.007)),
        *[Part("box", (0.006, 0.006, 0.005), (sx * 0.018, sy * 0.020, 0.005)) for sx in (1, -1) for sy in (1, -1)],
    ]


def _turtle() -> list[Part]:
    return [
        Part("ellipsoid", (0.040, 0.030, 0.016), (0.0, 0.0, 0.018)),
        Part("sphere", (0.010,), (0.046, 0.0, 0.016)),
        *[Part("cylinder", (0.007, 0.012), (sx * 0.024, sy * 0.026, 0.006)) for sx in (1, -1) for sy in (1, -1)],
        Part("capsule", (0.004, 0.006), (-0.042, 0.0, 0.010), ALONG_X),
    ]


def _dinosaur() -> list[Part]:
    return [
        Part("ellipsoid", (0.028, 0.015, 0.016), (0.0, 0.0, 0.045)),
        *_legs(0.016, 0.009, 0.006, 0.032),
        Part("capsule", (0.006, 0.035), (0.033, 0.0, 0.068), (0.0, 0.7, 0.0)),
        Part("ellipsoid", (0.011, 0.006, 0.006), (0.050, 0.0, 0.088)),
        Part("capsule", (0.006, 0.040), (-0.040, 0.0, 0.040), (0.0, -1.2, 0.0)),
        *[Part("box", (0.005, 0.002, 0.005), (dx, 0.0, 0.062)) for dx in (-0.012, 0.0, 0.012)],
    ]


def _banana() -> list[Part]:
    bend_radius, half_span, segments = 0.08, math.radians(38.0), 5
    parts = []
    step = 2.0 * half_span / segments
    for i in range(segments):
        theta = -half_span + (i + 0.5) * step
        radius = 0.015 if i in (0, segments - 1) else 0.019
        chord = 2.0 * bend_radius * math.sin(step / 2.0)
        parts.append(Part("capsule", (radius, chord),
                          (bend_radius * math.sin(theta), bend_radius * (1.0 - math.cos(theta)), 0.019),
                          (0.0, HALF_PI, theta)))
    return parts


def _mango() -> list[Part]:
    return [Part("ellipsoid", (0.045, 0.034, 0.031), (0.0, 0.0, 0.031)),
            Part("cylinder", (0.003, 0.006), (0.044, 0.0, 0.036), ALONG_X)]


def _lemon() -> list[Part]:
    return [Part("ellipsoid", (0.034, 0.025, 0.025), (0.0, 0.0, 0.025)),
            Part("capsule", (0.006, 0.006), (0.034, 0.0, 0.025), ALONG_X),
            Part("capsule", (0.006, 0.006), (-0.034, 0.0, 0.025), ALONG_X)]


def _ring(mid_radius: float, wall: float, height: float, segments: int, z0: float = 0.0) -> list[Part]:
    """A vertical tube of ``segments`` boxes standing on z = z0."""
    tangential = math.pi * mid_radius / segments * 1.05  # a little overlap closes the ring
    return [Part("box", (wall / 2.0, tangential, height / 2.0),
                 (mid_radius * math.cos(phi), mid_radius * math.sin(phi), z0 + height / 2.0), (0.0, 0.0, phi))
            for phi in (2.0 * math.pi * k / segments for k in range(segments))]


def _tape(segments: int) -> list[Part]:
    return _ring(0.040, 0.010, 0.026, segments)


def _mug(segments: int) -> list[Part]:
    radius, wall, height, bottom = 0.036, 0.005, 0.085, 0.006
    return [
        Part("cylinder", (radius, bottom), (0.0, 0.0, bottom / 2.0)),
        *_ring(radius - wall / 2.0, wall, height - bottom, segments, z0=bottom),
        Part("box", (0.008, 0.005, 0.004), (radius + 0.006, 0.0, 0.068)),  # the handle: two arms and a grip
        Part("box", (0.008, 0.005, 0.004), (radius + 0.006, 0.0, 0.022)),
        Part("box", (0.004, 0.005, 0.027), (radius + 0.012, 0.0, 0.045)),
    ]


def _bowl(segments: int) -> list[Part]:
    radius, wall, height, bottom = 0.048, 0.005, 0.040, 0.005
    return [Part("cylinder", (radius, bottom), (0.0, 0.0, bottom / 2.0)),
            *_ring(radius - wall / 2.0, wall, height - bottom, segments, z0=bottom)]


def _open_box() -> list[Part]:
    # The floor is thicker than the segmenter's foreground height (5 mm): a thinner one is the table to a camera.
    hx, hy, height, wall, floor = 0.045, 0.032, 0.040, 0.004, 0.008
    walls_z = floor + (height - floor) / 2.0
    return [Part("box", (hx, hy, floor / 2.0), (0.0, 0.0, floor / 2.0)),
            Part("box", (wall / 2.0, hy, (height - floor) / 2.0), (hx - wall / 2.0, 0.0, walls_z)),
            Part("box", (wall / 2.0, hy, (height - floor) / 2.0), (-hx + wall / 2.0, 0.0, walls_z)),
            Part("box", (hx, wall / 2.0, (height - floor) / 2.0), (0.0, hy - wall / 2.0, walls_z)),
            Part("box", (hx, wall / 2.0, (height - floor) / 2.0), (0.0, -hy + wall / 2.0, walls_z))]


def _tool() -> list[Part]:
    return [Part("cylinder", (0.011, 0.100), (-0.020, 0.0, 0.011), ALONG_X),  # the handle
            Part("box", (0.012, 0.030, 0.011), (0.042, 0.0, 0.011))]  # the head, across


def _bottle() -> list[Part]:
    axis_height = 0.030  # lying on its side
    return [
        Part("cylinder", (0.030, 0.085), (-0.012, 0.0, axis_height), ALONG_X),
        Part("cylinder", (0.020, 0.012), (0.037, 0.0, axis_height), ALONG_X),
        Part("cylinder", (0.013, 0.014), (0.049, 0.0, axis_height), ALONG_X),
        Part("cylinder", (0.014, 0.010), (0.060, 0.0, axis_height), ALONG_X),
    ]


def _box() -> list[Part]:
    return [Part("box", (0.040, 0.028, 0.022), (0.0, 0.0, 0.022))]


ANIMAL_SCALES = (0.8, 0.95)
PRODUCE_SCALES = (0.9, 1.05)
MODELS: dict[str, ObjectModel] = {
    "horse": ObjectModel(tuple(_horse()), 0.05, (0.50, 0.30, 0.15, 1.0), ANIMAL_SCALES),
    "crocodile": ObjectModel(tuple(_crocodile()), 0.05, (0.15, 0.45, 0.15, 1.0), ANIMAL_SCALES),
    "turtle": ObjectModel(tuple(_turtle()), 0.06, (0.10, 0.60, 0.60, 1.0), ANIMAL_SCALES),
    "dinosaur": ObjectModel(tuple(_dinosaur()), 0.05, (0.55, 0.25, 0.70, 1.0), ANIMAL_SCALES),
    "banana": ObjectModel(tuple(_banana()), 0.08, (0.95, 0.82, 0.25, 1.0), PRODUCE_SCALES),
    "mango": ObjectModel(tuple(_mango()), 0.11, (0.95, 0.50, 0.10, 1.0), PRODUCE_SCALES),
    "lemon": ObjectModel(tuple(_lemon()), 0.09, (0.85, 0.95, 0.20, 1.0), PRODUCE_SCALES),
    # A 10-sided collision ring keeps contacts cheap (16 segments made each physics step 8x slower); the looks
    # use 16, pybullet's limit of shapes per visual shape array (more are silently dropped).
    "tape": ObjectModel(tuple(_tape(10)), 0.07, (0.93, 0.91, 0.83, 1.0), PRODUCE_SCALES, visual_parts=tuple(_tape(16))),
    "bottle": ObjectModel(tuple(_bottle()), 0.10, (0.15, 0.35, 0.85, 1.0), PRODUCE_SCALES),
    "box": ObjectModel(tuple(_box()), 0.10, (0.80, 0.15, 0.15, 1.0), PRODUCE_SCALES),
    # The household families, at plausible masses (a ceramic mug is heavier still: 0.3 kg and up).
    "mug": ObjectModel(tuple(_mug(10)), 0.20, (0.92, 0.92, 0.88, 1.0), (0.9, 1.1), visual_parts=tuple(_mug(12))),
    "bowl": ObjectModel(tuple(_bowl(10)), 0.15, (0.85, 0.75, 0.60, 1.0), (0.85, 1.05), visual_parts=tuple(_bowl(15))),
    "open_box": ObjectModel(tuple(_open_box()), 0.06, (0.55, 0.45, 0.30, 1.0), (0.9, 1.1)),
    "ball": ObjectModel((Part("sphere", (0.025,), (0.0, 0.0, 0.025)),), 0.06, (0.95, 0.45, 0.10, 1.0), (0.6, 1.4)),
    "flat": ObjectModel((Part("box", (0.045, 0.030, 0.005), (0.0, 0.0, 0.005)),), 0.05, (0.20, 0.20, 0.22, 1.0), (0.9, 1.2)),
    "tall": ObjectModel((Part("cylinder", (0.025, 0.14), (0.0, 0.0, 0.07)),), 0.15, (0.62, 0.62, 0.62, 1.0), (0.85, 1.05)),
    "tool": ObjectModel(tuple(_tool()), 0.08, (0.75, 0.10, 0.10, 1.0), (0.9, 1.1)),
}


@lru_cache(maxsize=1)
def _mesh_dir() -> Path:
    folder = Path(tempfile.mkdtemp(prefix="hardware-sim-meshes-"))
    atexit.register(shutil.rmtree, folder, True)
    return folder


@lru_cache(maxsize=1)
def unit_sphere_mesh() -> str:
    """A unit UV sphere as an OBJ file; scaled per axis it is an ellipsoid (pybullet has no ellipsoid primitive)."""
    rings, sectors = 8, 14
    vertices = [(0.0, 0.0, 1.0)]
    for i in range(1, rings):
        theta = math.pi * i / rings
        vertices += [(math.sin(theta) * math.cos(2 * math.pi * j / sectors),
                      math.sin(theta) * math.sin(2 * math.pi * j / sectors), math.cos(theta)) for j in range(sectors)]
    vertices.append((0.0, 0.0, -1.0))
    faces = [(1, 2 + j, 2 + (j + 1) % sectors) for j in range(sectors)]
    for i in range(rings - 2):
        a0, b0 = 2 + i * sectors, 2 + (i + 1) * sectors
        for j in range(sectors):
            j1 = (j + 1) % sectors
            faces += [(a0 + j, b0 + j, b0 + j1), (a0 + j, b0 + j1, a0 + j1)]
    last, bottom = 2 + (rings - 2) * sectors, len(vertices)
    faces += [(last + j, bottom, last + (j + 1) % sectors) for j in range(sectors)]
    lines = [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"vn {x:.6f} {y:.6f} {z:.6f}" for x, y, z in vertices]
    lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in faces]
    path = _mesh_dir() / "unit_sphere.obj"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def _shape_arrays(parts: list[Part], scale: float, centre: np.ndarray) -> tuple[dict, list, list]:
    """pybullet's per-shape argument lists for a compound shape, plus the part frames relative to ``centre``."""
    types, radii, half_extents, lengths, files, mesh_scales, positions, orientations = ([] for _ in range(8))
    for part in parts:
        s = [v * scale for v in part.size]
        radius, half, length, file, mesh_scale = 0.0, [0.0, 0.0, 0.0], 0.0, "", [1.0, 1.0, 1.0]
        if part.kind == "box":
            shape, half = pybullet.GEOM_BOX, s
        elif part.kind in ("cylinder", "capsule"):
            shape = pybullet.GEOM_CYLINDER if part.kind == "cylinder" else pybullet.GEOM_CAPSULE
            radius, length = s[0], s[1]
        elif part.kind == "sphere":
            shape, radius = pybullet.GEOM_SPHERE, s[0]
        else:
            shape, file, mesh_scale = pybullet.GEOM_MESH, unit_sphere_mesh(), s
        types.append(shape)
        radii.append(radius)
        half_extents.append(half)
        lengths.append(length)
        files.append(file)
        mesh_scales.append(mesh_scale)
        positions.append(list(np.asarray(part.position) * scale - centre))
        orientations.append(pybullet.getQuaternionFromEuler(part.rpy))
    arrays = dict(shapeTypes=types, radii=radii, halfExtents=half_extents, lengths=lengths, fileNames=files,
                  meshScales=mesh_scales)
    return arrays, positions, orientations


def create_category_object(client: int, category: str, position, orientation, scale: float = 1.0,
                           rgba: tuple[float, float, float, float] | None = None) -> int:
    """Build one object of ``category`` as a single rigid body at ``position`` / ``orientation`` (x, y, z, w)."""
    if category not in MODELS:
        raise SceneError(f"unknown object category '{category}': use one of {', '.join(CATEGORIES + FAMILIES)} or '{SHAPE}'")
    model = MODELS[category]
    parts = list(model.parts)
    volumes = np.array([p.volume for p in parts])
    centre = (volumes[:, None] * np.array([p.position for p in parts])).sum(0) / volumes.sum() * scale
    arrays, positions, orientations = _shape_arrays(parts, scale, centre)
    col = pybullet.createCollisionShapeArray(**arrays, collisionFramePositions=positions,
                                             collisionFrameOrientations=orientations, physicsClientId=client)
    if model.visual_parts is not None:
        arrays, positions, orientations = _shape_arrays(list(model.visual_parts), scale, centre)
    vis = pybullet.createVisualShapeArray(**arrays, visualFramePositions=positions,
                                          visualFrameOrientations=orientations, physicsClientId=client)
    body = pybullet.createMultiBody(model.mass * scale ** 3, col, vis, basePosition=list(position),
                                    baseOrientation=list(orientation), physicsClientId=client)
    pybullet.changeVisualShape(body, -1, rgbaColor=list(rgba or model.rgba), physicsClientId=client)
    return body


def resolve_data_path(reference: str, base_dir: Path | None = None) -> Path:
    """A file named in a scene: ``pybullet_data:...`` inside the pybullet package, else relative to ``base_dir``."""
    if reference.startswith(PYBULLET_DATA_PREFIX):
        return Path(pybullet_data.getDataPath()) / reference[len(PYBULLET_DATA_PREFIX):]
    path = Path(reference).expanduser()
    if not path.is_absolute() and base_dir is not None:
        path = base_dir / path
    return path


def random_shape_reference(index: int) -> str:
    return f"{PYBULLET_DATA_PREFIX}random_urdfs/{index:03d}/{index:03d}.urdf"


def load_urdf_object(client: int, urdf: Path, position, orientation, scale: float = 1.0) -> int:
    """Load an object URDF (e.g. one of pybullet's random shapes); SceneError with the file name if it cannot be loaded."""
    if not urdf.is_file():
        raise SceneError(f"{urdf}: object URDF not found: check the path in the scene file")
    try:
        return pybullet.loadURDF(str(urdf), basePosition=list(position), baseOrientation=list(orientation),
                                 globalScaling=scale, physicsClientId=client)
    except pybullet.error as exc:
        raise SceneError(f"{urdf}: pybullet cannot load this URDF ({exc}): check its XML and mesh files") from exc


def load_mesh_object(client: int, mesh: Path, position, orientation, scale: float = 1.0, mass: float = 0.1,
                     rgba=(0.6, 0.6, 0.6, 1.0)) -> int:
    """A rigid body from a mesh file (OBJ / STL, metres); its collision shape is the mesh's convex hull."""
    if not mesh.is_file():
        raise SceneError(f"{mesh}: mesh file not found: check the path in the scene file")
    try:
        col = pybullet.createCollisionShape(pybullet.GEOM_MESH, fileName=str(mesh), meshScale=[scale] * 3,
                                            physicsClientId=client)
        vis = pybullet.createVisualShape(pybullet.GEOM_MESH, fileName=str(mesh), meshScale=[scale] * 3,
                                         rgbaColor=list(rgba), physicsClientId=client)
        if col < 0 or vis < 0:
            raise pybullet.error("no shape created")
        return pybullet.createMultiBody(mass, col, vis, basePosition=list(position),
                                        baseOrientation=list(orientation), physicsClientId=client)
    except pybullet.error as exc:
        raise SceneError(f"{mesh}: pybullet cannot load this mesh ({exc}): use an OBJ or STL file in metres") from exc

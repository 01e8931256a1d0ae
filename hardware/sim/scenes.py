"""Scenes: which objects lie where. Built from a name and a seed, or read from a JSON scene file.

``build_scene_spec(name, seed)`` samples a scene and lets it settle in a
private physics client (no robot), so the spec it returns holds resting poses;
a sample whose objects fall off the workspace, keep moving or interpenetrate
is re-drawn from the next seeded attempt, so the same (name, seed) always gives
the same spec. Scene names: ``single`` (one object), ``cluttered`` (4-8 objects
side by side, some touching), ``stacked`` (objects partly on top of others).
With ``shape_variants`` (the randomised world's scenes) every procedural object
also gets a shape seed, drawn from a stream of its own, so that the plain
scenes' draws stay what they were.

A scene file (JSON) lists objects, each with a ``category`` (one of CATEGORIES or FAMILIES)
or a ``urdf`` / ``mesh`` file (category then defaults to ``shape``), a
``position`` [x, y] or [x, y, z] in the robot base frame (metres; without z
the object is put down on the table), an optional ``orientation`` quaternion
[x, y, z, w] or ``yaw`` (rad), an optional ``scale`` and, for a procedural
category, an optional ``shape``: the seed of its shape variant (objects.ShapeVariant;
without it, the canonical shape)::

    {"objects": [{"category": "box", "position": [0.0, -0.45], "yaw": 0.3},
                 {"urdf": "pybullet_data:random_urdfs/007/007.urdf", "position": [0.08, -0.40], "scale": 0.8}]}

Beside ``objects`` a scene file may hold ``seed`` (of its depth noise), ``name`` and ``description``; any other
key is refused, as a misspelt one would otherwise be silently ignored. Relative file paths are relative to the scene file; ``pybullet_data:`` names a
file inside the pybullet package.
"""
from __future__ import annotations

import difflib
import json
import math
import xml.etree.ElementTree as ElementTree
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path

import numpy as np
import pybullet

from hardware.errors import SceneError
from hardware.robot_description import load_description
from hardware.sim.objects import (
    CATEGORIES,
    FAMILIES,
    MODELS,
    SHAPE,
    RANDOM_SHAPE_COUNT,
    create_category_object,
    load_mesh_object,
    load_urdf_object,
    random_shape_reference,
    resolve_data_path,
)
from hardware.sim.world import SimWorld

SCENE_NAMES = ("single", "cluttered", "stacked")
# The scene `executive run` uses when none is given: five objects of the paper's categories, apart.
DEFAULT_SCENE_FILE = Path(__file__).with_name("default_scene.json")
SHAPE_PROBABILITY = 0.15  # share of random pybullet shapes among sampled objects
HELD_OUT_SHAPE_EVERY = 5  # random shapes 0, 5, 10, ...: held out of the grasp network's training data
SHAPE_EXTENT_RANGE = (0.05, 0.08)  # m, largest side of a sampled random shape
STACK_BASES = ("box", "tape", "turtle", "crocodile", "mango", "bottle")
# Arrangements tried per seed before giving up; each attempt has its own seeded draw, so a larger limit
# leaves every scene that built before unchanged. Stacked dinosaur scenes need up to 32 (seed 203018).
MAX_ATTEMPTS = 100
DROP_CLEARANCE = 0.002  # m above the support when an object is put down
SETTLE_MAX_S = 2.0
REST_LINEAR = 0.005  # m/s
REST_ANGULAR = 0.05  # rad/s
MAX_PENETRATION = 0.004  # m; deeper contacts between objects count as overlapping
OBJECT_KEYS = {"category", "urdf", "mesh", "position", "orientation", "yaw", "scale", "shape"}
SCENE_KEYS = {"name", "seed", "objects", "description"}  # description: a note for people, not read
MAX_SCENE_OBJECTS = 64  # more than a table holds
MAX_SCENE_FILE_BYTES = 1 << 20
MAX_SEED = 2**32 - 1
SHAPE_VARIANT_STREAM = 7919  # tags the shape seeds' random stream apart from the arrangement's


@dataclass(frozen=True)
class ObjectSpec:
    """One object of a scene. ``orientation`` is a quaternion (x, y, z, w); ``position`` its base (centre of mass) in m.

    ``position`` may have z = None: put the object down on the table at (x, y).
    ``source`` is a URDF or mesh reference for non-procedural objects (``pybullet_data:...`` or a path).
    ``shape`` is a procedural object's shape variant seed (None: its canonical shape).
    """

    category: str
    position: tuple[float, float, float | None]
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    scale: float = 1.0
    urdf: str | None = None
    mesh: str | None = None
    shape: int | None = None

    def to_json(self) -> dict:
        data: dict = {"category": self.category, "position": [v for v in self.position if v is not None],
                      "orientation": list(self.orientation), "scale": self.scale}
        if self.shape is not None:
            data["shape"] = self.shape
        if self.urdf:
            data["urdf"] = self.urdf
        if self.mesh:
            data["mesh"] = self.mesh
        return data


@dataclass(frozen=True)
class SceneSpec:
    name: str
    seed: int
    objects: tuple[ObjectSpec, ...]
    base_dir: Path | None = field(default=None, compare=False)  # where relative file references are resolved
    # Index of the object drawn for build_scene_spec's ``category`` (in a stacked scene: one lying on
    # another object), None otherwise; the evaluation's click target. Not part of scene files.
    target: int | None = field(default=None, compare=False)

    def to_json(self) -> dict:
        return {"name": self.name, "seed": self.seed, "objects": [o.to_json() for o in self.objects]}


def spawn_object(client: int, spec: ObjectSpec, base_dir: Path | None = None) -> int:
    """Create the body for ``spec``; a position without z is lowered onto the table."""
    x, y, z = spec.position
    start = (x, y, 0.5 if z is None else z)
    if spec.urdf:
        body = load_urdf_object(client, resolve_data_path(spec.urdf, base_dir), start, spec.orientation, spec.scale)
    elif spec.mesh:
        body = load_mesh_object(client, resolve_data_path(spec.mesh, base_dir), start, spec.orientation, spec.scale)
    else:
        body = create_category_object(client, spec.category, start, spec.orientation, spec.scale, shape=spec.shape)
    if z is None:
        lowest = pybullet.getAABB(body, -1, physicsClientId=client)[0][2]
        pybullet.resetBasePositionAndOrientation(body, (x, y, start[2] - lowest + DROP_CLEARANCE), spec.orientation,
                                                 physicsClientId=client)
    return body


def _yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


class _Sampler:
    """Draws one candidate scene into a fresh private world (table only) and checks that it settles."""

    def __init__(self, name: str, seed: int, attempt: int, category: str | None = None, shape_variants: bool = False):
        self.rng = np.random.default_rng([seed, attempt, SCENE_NAMES.index(name)])
        self.shape_rng = (np.random.default_rng([seed, attempt, SCENE_NAMES.index(name), SHAPE_VARIANT_STREAM])
                          if shape_variants else None)
        self.required_category = category  # the first freely drawn object gets it (a stacked scene's first top object)
        self.target: int | None = None  # index of that object
        cfg = load_description().config["workcell"]
        self.centre = np.array(cfg["workspace_centre"], dtype=float)
        self.half_size = np.array(cfg["scene_area_size"], dtype=float) / 2.0
        self.world = SimWorld()
        self.bodies: list[int] = []
        self.specs: list[ObjectSpec] = []

    @property
    def client(self) -> int:
        return self.world.client

    def random_spec(self, categories=CATEGORIES) -> ObjectSpec:
        yaw = float(self.rng.uniform(-math.pi, math.pi))
        if categories is CATEGORIES and self.required_category == SHAPE:
            self.required_category = None
            self.target = len(self.specs)
            # Only the grasp network's held-out shapes (perception.training.grasp_data: every fifth) are targets.
            return self._shape_spec(HELD_OUT_SHAPE_EVERY * int(self.rng.integers(RANDOM_SHAPE_COUNT // HELD_OUT_SHAPE_EVERY)), yaw)
        if categories is CATEGORIES and self.required_category is not None:
            categories, self.required_category = (self.required_category,), None
            self.target = len(self.specs)  # add() appends the spec drawn here
        elif categories is CATEGORIES and self.rng.random() < SHAPE_PROBABILITY:
            return self._shape_spec(int(self.rng.integers(RANDOM_SHAPE_COUNT)), yaw)
        category = str(categories[int(self.rng.integers(len(categories)))])
        scale = float(self.rng.uniform(*MODELS[category].scale_range))
        shape = None if self.shape_rng is None else int(self.shape_rng.integers(MAX_SEED + 1))
        return ObjectSpec(category, (0.0, 0.0, None), _yaw_quaternion(yaw), round(scale, 4), shape=shape)

    def _shape_spec(self, index: int, yaw: float) -> ObjectSpec:
        """Random shape ``index``, its size drawn (add() normalises it)."""
        extent = float(self.rng.uniform(*SHAPE_EXTENT_RANGE))
        return ObjectSpec(SHAPE, (0.0, 0.0, None), _yaw_quaternion(yaw), extent, urdf=random_shape_reference(index))

    def add(self, spec: ObjectSpec) -> int:
        """Create ``spec`` at the origin, resting on the table; random shapes get their size normalised here."""
        if spec.category == SHAPE:
            probe = spawn_object(self.client, ObjectSpec(SHAPE, (0.0, 0.0, None), spec.orientation, 1.0, urdf=spec.urdf))
            lo, hi = pybullet.getAABB(probe, -1, physicsClientId=self.client)
            pybullet.removeBody(probe, physicsClientId=self.client)
            spec = ObjectSpec(SHAPE, spec.position, spec.orientation,
                              round(spec.scale / max(np.subtract(hi, lo)), 4), urdf=spec.urdf)
        body = spawn_object(self.client, spec)
        self.world.apply_contact_friction(body)
        self.bodies.append(body)
        self.specs.append(spec)
        return body

    def move_to(self, body: int, xy, z_bottom: float = 0.0) -> None:
        pos, orn = pybullet.getBasePositionAndOrientation(body, physicsClientId=self.client)
        lowest = pybullet.getAABB(body, -1, physicsClientId=self.client)[0][2]
        z = pos[2] - lowest + z_bottom + DROP_CLEARANCE
        pybullet.resetBasePositionAndOrientation(body, (float(xy[0]), float(xy[1]), z), orn, physicsClientId=self.client)

    def clearance(self, body: int, limit: float = 0.05) -> float:
        """Smallest distance from ``body`` to any other object (``limit`` if none is closer)."""
        nearest = limit
        for other in self.bodies:
            if other != body:
                points = pybullet.getClosestPoints(body, other, limit, physicsClientId=self.client)
                nearest = min([nearest] + [p[8] for p in points])
        return nearest

    def inside_workspace(self, body: int, margin: float = 0.0) -> bool:
        lo, hi = pybullet.getAABB(body, -1, physicsClientId=self.client)
        lo_ok = np.all(np.array(lo[:2]) >= self.centre - self.half_size - margin)
        hi_ok = np.all(np.array(hi[:2]) <= self.centre + self.half_size + margin)
        return bool(lo_ok and hi_ok)

    def place_free(self, body: int, tries: int = 60) -> bool:
        """Put ``body`` at a random free spot in the workspace."""
        for _ in range(tries):
            xy = self.centre + self.rng.uniform(-1.0, 1.0, 2) * (self.half_size - 0.04)
            self.move_to(body, xy)
            if self.inside_workspace(body) and self.clearance(body) > 0.005:
                return True
        return False

    def place_touching(self, body: int, neighbour: int) -> bool:
        """Slide ``body`` towards ``neighbour`` from a random direction until it (almost) touches."""
        target = np.array(pybullet.getBasePositionAndOrientation(neighbour, physicsClientId=self.client)[0][:2])
        angle = self.rng.uniform(-math.pi, math.pi)
        direction = np.array([math.cos(angle), math.sin(angle)])
        last_free = None
        for distance in np.arange(0.16, 0.0, -0.002):
            self.move_to(body, target + direction * distance)
            gap = self.clearance(body)
            if gap <= 0.0015:
                break
            if self.inside_workspace(body):
                last_free = target + direction * distance
        if last_free is None:
            return False
        self.move_to(body, last_free)
        return self.clearance(body) > 0.0

    def place_on(self, body: int, support: int) -> bool:
        """Put ``body`` partly on top of ``support``: its centre over the support's footprint, off-centre."""
        lo, hi = pybullet.getAABB(support, -1, physicsClientId=self.client)
        centre = (np.array(lo[:2]) + np.array(hi[:2])) / 2.0
        half = (np.array(hi[:2]) - np.array(lo[:2])) / 2.0
        for _ in range(20):
            xy = centre + self.rng.uniform(-0.6, 0.6, 2) * half
            self.move_to(body, xy, z_bottom=hi[2])
            if self.inside_workspace(body) and self.clearance(body) > 0.0:
                return True
        return False

    def settle(self) -> bool:
        """Step until every object rests (or time runs out); True when all rest, inside the workspace, not overlapping."""
        at_rest_steps = 0
        for _ in range(int(SETTLE_MAX_S * self.world.rate_hz) // 12):
            self.world.step(12)
            moving = False
            for body in self.bodies:
                v, w = pybullet.getBaseVelocity(body, physicsClientId=self.client)
                if np.linalg.norm(v) > REST_LINEAR or np.linalg.norm(w) > REST_ANGULAR:
                    moving = True
                    break
            at_rest_steps = 0 if moving else at_rest_steps + 12
            if at_rest_steps >= 24:
                break
        else:
            return False
        for body in self.bodies:
            if not self.inside_workspace(body, margin=0.02):
                return False
            if pybullet.getAABB(body, -1, physicsClientId=self.client)[0][2] < -0.01:
                return False
            for other in self.bodies:
                if other > body:
                    contacts = pybullet.getContactPoints(body, other, physicsClientId=self.client)
                    if any(c[8] < -MAX_PENETRATION for c in contacts):
                        return False
        return True

    def is_stacked(self) -> bool:
        """At least one object rests on another object rather than on the table."""
        table = self.world.table_id
        for body in self.bodies:
            on_table = pybullet.getContactPoints(body, table, physicsClientId=self.client)
            lowest = pybullet.getAABB(body, -1, physicsClientId=self.client)[0][2]
            on_object = any(pybullet.getContactPoints(body, other, physicsClientId=self.client)
                            for other in self.bodies if other != body)
            if on_object and (not on_table or lowest > 0.01):
                return True
        return False

    def resting_specs(self) -> tuple[ObjectSpec, ...]:
        out = []
        for body, spec in zip(self.bodies, self.specs):
            pos, orn = pybullet.getBasePositionAndOrientation(body, physicsClientId=self.client)
            out.append(replace(spec, position=tuple(float(v) for v in pos), orientation=tuple(float(v) for v in orn)))
        return tuple(out)


def _draw(name: str, sampler: _Sampler) -> bool:
    rng = sampler.rng
    if name == "single":
        body = sampler.add(sampler.random_spec())
        xy = sampler.centre + rng.uniform(-0.05, 0.05, 2)
        sampler.move_to(body, xy)
        return sampler.settle()
    if name == "cluttered":
        for i in range(int(rng.integers(4, 9))):
            body = sampler.add(sampler.random_spec())
            touching = i > 0 and rng.random() < 0.6 and sampler.place_touching(body, sampler.bodies[int(rng.integers(i))])
            if not touching and not sampler.place_free(body):
                return False
        return sampler.settle()
    supports = []
    for _ in range(int(rng.integers(1, 3))):
        body = sampler.add(sampler.random_spec(STACK_BASES))
        if not sampler.place_free(body):
            return False
        supports.append(body)
    for _ in range(int(rng.integers(1, 4))):
        body = sampler.add(sampler.random_spec())
        if not sampler.place_on(body, supports[int(rng.integers(len(supports)))]):
            return False
    return sampler.settle() and sampler.is_stacked()


@lru_cache(maxsize=64)
def build_scene_spec(name: str, seed: int, category: str | None = None, shape_variants: bool = False) -> SceneSpec:
    """The scene ``name`` (single / cluttered / stacked) for ``seed``, with settled object poses.

    With ``category``, the scene holds at least one object of that category (evaluation trials per category);
    ``SHAPE`` asks for one of the random shapes the grasp network never trained on. With ``shape_variants``,
    each procedural object is drawn in a shape variant of its own (the randomised world's scenes).
    """
    if name not in SCENE_NAMES:
        raise SceneError(f"unknown scene '{name}': use one of {', '.join(SCENE_NAMES)} or a scene file (.json)")
    if category is not None and category not in CATEGORIES + FAMILIES + (SHAPE,):
        raise SceneError(f"unknown category '{category}': known categories are {', '.join(CATEGORIES + FAMILIES + (SHAPE,))}")
    for attempt in range(MAX_ATTEMPTS):
        sampler = _Sampler(name, int(seed), attempt, category, shape_variants)
        try:
            if _draw(name, sampler):
                return SceneSpec(name, int(seed), sampler.resting_specs(), target=sampler.target)
        finally:
            sampler.world.close()
    raise SceneError(f"scene '{name}' seed {seed}: no stable arrangement in {MAX_ATTEMPTS} attempts: try another seed")


def _is_file(path: Path) -> bool:
    """Path.is_file, but False (not an exception) for a name the system refuses (too long, a NUL byte)."""
    try:
        return path.is_file()
    except (OSError, ValueError):
        return False


def _check_urdf(urdf: Path, where: str) -> None:
    """Catch a broken object URDF here with a clear line (pybullet itself only says 'Cannot load URDF file')."""
    try:
        root = ElementTree.parse(urdf).getroot()
    except (ElementTree.ParseError, OSError, RecursionError) as exc:
        raise SceneError(f"{where}: URDF '{urdf}' is not readable XML ({_short(str(exc), 80)})") from None
    if root.tag != "robot" or root.find("link") is None:
        raise SceneError(f"{where}: URDF '{urdf}' has no <robot> with a <link>")
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename", "")
        if filename.startswith("package://"):
            continue  # resolved by pybullet's search path, not checkable here
        if not _is_file(urdf.parent / filename):
            raise SceneError(f"{where}: URDF '{urdf}' refers to mesh '{filename}', which does not exist")


def _short(value, limit: int = 60) -> str:
    """``repr(value)`` cut short, so that an error about a value stays one readable line."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _number_list(value, lengths: tuple[int, ...], what: str, where: str) -> list[float]:
    if not isinstance(value, list) or len(value) not in lengths or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value):
        raise SceneError(f"{where}: '{what}' must be a list of {' or '.join(map(str, lengths))} finite numbers, "
                         f"got {_short(value)}")
    return [float(v) for v in value]


def _object_from_json(item, where: str, base_dir: Path) -> ObjectSpec:
    if not isinstance(item, dict):
        raise SceneError(f"{where}: each object must be a JSON object with 'category' or 'urdf'/'mesh' and 'position'")
    unknown = set(item) - OBJECT_KEYS
    if unknown:
        raise SceneError(f"{where}: unknown key(s) {', '.join(sorted(unknown))[:60]}: allowed are "
                         f"{', '.join(sorted(OBJECT_KEYS))}")
    urdf, mesh = item.get("urdf"), item.get("mesh")
    if urdf is not None and mesh is not None:
        raise SceneError(f"{where}: give either 'urdf' or 'mesh', not both")
    category = item.get("category", SHAPE if (urdf or mesh) else None)
    if category is None:
        raise SceneError(f"{where}: missing 'category' (one of {', '.join(CATEGORIES)}) or a 'urdf' / 'mesh' file")
    if not isinstance(category, str) or category not in CATEGORIES + FAMILIES + (SHAPE,):
        raise SceneError(f"{where}: unknown category {_short(category, 20)}: use one of {', '.join(CATEGORIES + FAMILIES)} "
                         f"or '{SHAPE}' with a urdf/mesh")
    if category == SHAPE and not (urdf or mesh):
        raise SceneError(f"{where}: category '{SHAPE}' needs a 'urdf' or 'mesh' file")
    for key, ref in (("urdf", urdf), ("mesh", mesh)):
        if ref is not None:
            if not isinstance(ref, str) or not ref:
                raise SceneError(f"{where}: '{key}' must be a file path")
            path = resolve_data_path(ref, base_dir)
            if not _is_file(path):
                raise SceneError(f"{where}: {key} file {_short(ref)} not found (relative paths are relative to the scene file)")
            if key == "urdf":
                _check_urdf(path, where)
    if "position" not in item:
        raise SceneError(f"{where}: missing 'position' [x, y] or [x, y, z] in metres (robot base frame)")
    position = _number_list(item["position"], (2, 3), "position", where)
    if "orientation" in item and "yaw" in item:
        raise SceneError(f"{where}: give either 'orientation' or 'yaw', not both")
    if "orientation" in item:
        q = np.array(_number_list(item["orientation"], (4,), "orientation", where))
        if np.linalg.norm(q) < 1e-6:
            raise SceneError(f"{where}: 'orientation' must be a non-zero quaternion [x, y, z, w]")
        norm = float(np.linalg.norm(q))
        orientation = tuple(float(v) for v in (q if abs(norm - 1.0) < 1e-9 else q / norm))  # exact round trip
    else:
        yaw = item.get("yaw", 0.0)
        if not isinstance(yaw, (int, float)) or isinstance(yaw, bool) or not math.isfinite(yaw):
            raise SceneError(f"{where}: 'yaw' must be a number (rad), got {_short(yaw)}")
        orientation = _yaw_quaternion(float(yaw))
    scale = item.get("scale", 1.0)
    if not isinstance(scale, (int, float)) or isinstance(scale, bool) or not 0.05 <= scale <= 5.0:
        raise SceneError(f"{where}: 'scale' must be a number between 0.05 and 5, got {_short(scale)}")
    shape = item.get("shape")
    if shape is not None:
        if urdf or mesh:
            raise SceneError(f"{where}: 'shape' (a shape variant seed) is for the procedural categories, not a urdf / mesh")
        if not isinstance(shape, int) or isinstance(shape, bool) or not 0 <= shape <= MAX_SEED:
            raise SceneError(f"{where}: 'shape' must be an integer 0..{MAX_SEED} (a shape variant seed), got {_short(shape)}")
    table = load_description().config["workcell"]
    half = np.array(table["table_size"]) / 2.0
    if np.any(np.abs(np.array(position[:2]) - np.array(table["table_centre"])) > half):
        raise SceneError(f"{where}: position {position[:2]} is off the table (centre {table['table_centre']}, size {table['table_size']})")
    xyz = (position[0], position[1], position[2] if len(position) == 3 else None)
    return ObjectSpec(category, xyz, orientation, float(scale), urdf, mesh, shape)


def scene_from_json(data, source: str, base_dir: Path) -> SceneSpec:
    """Validate parsed scene-file content; every problem is a one-line SceneError naming ``source``."""
    if not isinstance(data, dict) or not isinstance(data.get("objects"), list) or not data["objects"]:
        raise SceneError(f"{source}: a scene file is a JSON object with a non-empty 'objects' list")
    unknown = sorted(set(data) - SCENE_KEYS)
    if unknown:
        close = difflib.get_close_matches(unknown[0], SCENE_KEYS, n=1)
        hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise SceneError(f"{source}: unknown key {_short(unknown[0])}{hint}: a scene file has {', '.join(sorted(SCENE_KEYS))}")
    if len(data["objects"]) > MAX_SCENE_OBJECTS:
        raise SceneError(f"{source}: {len(data['objects'])} objects; a scene holds at most {MAX_SCENE_OBJECTS}")
    objects = tuple(_object_from_json(item, f"{source}: object {i}", base_dir) for i, item in enumerate(data["objects"]))
    seed = data.get("seed", 0)
    if not isinstance(seed, int) or isinstance(seed, bool) or not 0 <= seed <= MAX_SEED:
        raise SceneError(f"{source}: 'seed' must be an integer 0..{MAX_SEED}, got {_short(seed)}")
    name = data.get("name", Path(source).stem)
    if not isinstance(name, str):
        raise SceneError(f"{source}: 'name' must be a string, got {_short(name)}")
    return SceneSpec(name, seed, objects, base_dir)


def load_scene_file(path: str | Path) -> SceneSpec:
    """Read a JSON scene file (see the module docstring for its format)."""
    path = Path(path)
    try:
        with open(path, "rb") as file:
            raw = file.read(MAX_SCENE_FILE_BYTES + 1)  # bounded: the path may name a device or a pipe
    except OSError as exc:
        raise SceneError(f"{path}: cannot read scene file ({exc.strerror})") from None
    if len(raw) > MAX_SCENE_FILE_BYTES:
        raise SceneError(f"{path}: larger than a scene file can be ({MAX_SCENE_FILE_BYTES} bytes)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SceneError(f"{path}: not UTF-8 text (byte {exc.start}); save the scene file as UTF-8") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SceneError(f"{path}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    except RecursionError:
        raise SceneError(f"{path}: JSON nested too deeply to be a scene file") from None
    except ValueError as exc:  # e.g. an integer literal of thousands of digits
        raise SceneError(f"{path}: not a usable JSON scene ({_short(str(exc), 80)})") from None
    return scene_from_json(data, str(path), path.resolve().parent)


def write_scene_file(spec: SceneSpec, path: str | Path) -> None:
    """Write ``spec`` as a scene file that :func:`load_scene_file` reads back to the same spec."""
    Path(path).write_text(json.dumps(spec.to_json(), indent=2) + "\n")

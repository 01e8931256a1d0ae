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

Each builder draws its proportions from a ``ShapeVariant``: a seed gives one
variant of the category (a banana's length, curl and thickness, a bottle's
girth, length, shoulder and neck, a box's three sides, the animals' leg
length and spread, body length and neck and tail angles, the fruits' axes,
a tape's radius, wall and width, the families' sides and heights; a ball's
one proportion is its size), no seed the canonical shape (a scene object
without a ``shape`` seed gets it). Variants keep their parts touching, the
object resting on its own parts at z = 0 and its narrow side within 7 cm at
the top of its scales, or where the canonical shape is wider already (the
rings, the mango, the open box, the flat object) within the canonical width.
A variant's mass is the canonical mass times its volume over the canonical
volume.
"""
from __future__ import annotations

import atexit
import math
import shutil
import tempfile
from dataclasses import dataclass
from functools import lru_cache, partial
from pathlib import Path
from typing import Callable

import numpy as np
import pybullet
import pybullet_data

from hardware.errors import SceneError

CATEGORIES = ("horse", "crocodile", "turtle", "dinosaur", "banana", "mango", "lemon", "tape", "bottle", "box")
FAMILIES = ("mug", "bowl", "open_box", "ball", "flat", "tall", "tool")
SHAPE = "shape"  # category label of objects no detector knows (random shapes, user meshes / URDFs)
# The object sets an evaluation draws its targets from (`executive eval --objects`), by name.
OBJECT_SETS = {"categories": CATEGORIES, "household": FAMILIES, "shapes": (SHAPE,)}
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
    build: Callable[[ShapeVariant], list[Part]]  # the collision parts of one shape variant
    mass: float  # kg at scale 1 in the canonical shape; a variant's scales with its volume
    rgba: tuple[float, float, float, float]
    scale_range: tuple[float, float]  # scales the scene sampler draws from
    build_visual: Callable[[ShapeVariant], list[Part]] | None = None  # finer looks, where contacts are costly

    def parts(self, shape: int | None = None) -> tuple[Part, ...]:
        """The collision parts of shape variant ``shape`` (None: the canonical shape)."""
        return tuple(self.build(ShapeVariant(shape)))

    def visual_parts(self, shape: int | None = None) -> tuple[Part, ...]:
        return self.parts(shape) if self.build_visual is None else tuple(self.build_visual(ShapeVariant(shape)))

    def variant_mass(self, shape: int | None = None) -> float:
        """kg at scale 1: the canonical mass times the variant's volume over the canonical one."""
        return self.mass * (_volume(self.parts(shape)) / _volume(self.parts()))


def _volume(parts) -> float:
    return sum(p.volume for p in parts)


HALF_PI = math.pi / 2.0
ALONG_X = (0.0, HALF_PI, 0.0)  # turns a cylinder's z axis onto x


class ShapeVariant:
    """One seeded draw of an object's proportions (a scene object's ``shape`` seed).

    The canonical shape (seed None) draws nothing: every factor is exactly 1 and every offset exactly 0, so
    a builder's arithmetic (``fixed * factor``, ``fixed + offset``) gives the canonical parts bit for bit.
    """

    def __init__(self, seed: int | None = None):
        self._rng = None if seed is None else np.random.default_rng(seed)

    def factor(self, low: float, high: float) -> float:
        return 1.0 if self._rng is None else float(self._rng.uniform(low, high))

    def offset(self, low: float, high: float) -> float:
        return 0.0 if self._rng is None else float(self._rng.uniform(low, high))


def _hinged_shift(reach: float, angle: float, canonical_reach: float, canonical_angle: float) -> tuple[float, float]:
    """How far a point ``reach`` from a hinge, at ``angle`` from the plane's first axis, moves from its canonical
    place: exactly (0, 0) for the canonical shape, so that canonical centres stay their fixed numbers.
    A part pitched by p about y has its z axis at angle p in the (z, x) plane."""
    return (reach * math.cos(angle) - canonical_reach * math.cos(canonical_angle),
            reach * math.sin(angle) - canonical_reach * math.sin(canonical_angle))


def _legs(x: float, y: float, radius: float, length: float) -> list[Part]:
    return [Part("cylinder", (radius, length), (sx * x, sy * y, length / 2.0)) for sx in (1, -1) for sy in (1, -1)]


def _horse(v: ShapeVariant) -> list[Part]:
    body, legs = v.factor(0.85, 1.2), v.factor(0.8, 1.25)
    spread_x, spread_y = v.factor(0.85, 1.1), v.factor(0.9, 1.25)
    neck_turn, tail_turn = v.offset(-0.25, 0.3), v.offset(-0.3, 0.3)
    # The canonical tail hangs 5 mm clear of the rump; a variant's root is set into it.
    tail_tuck_x, tail_tuck_z = v.offset(0.010, 0.013), v.offset(0.008, 0.011)
    grow = 0.0225 * (body - 1.0)  # how far each end of the body moves out
    rise = 0.036 * (legs - 1.0)
    neck_pitch, tail_pitch = 0.6 + neck_turn, -0.5 + tail_turn
    neck_dz, neck_dx = _hinged_shift(0.0175, neck_pitch, 0.0175, 0.6)  # about the neck's foot on the body
    tail_dz, tail_dx = _hinged_shift(0.015, tail_pitch, 0.015, -0.5)  # about the tail's root
    return [
        Part("capsule", (0.016, 0.045 * body), (0.0, 0.0, 0.049 + rise), ALONG_X),
        *_legs(0.024 * body * spread_x, 0.009 * spread_y, 0.005, 0.036 * legs),
        Part("cylinder", (0.008, 0.035), (0.038 + grow + neck_dx, 0.0, 0.072 + rise + neck_dz), (0.0, neck_pitch, 0.0)),
        Part("box", (0.016, 0.007, 0.008), (0.056 + grow + 2.0 * neck_dx, 0.0, 0.090 + rise + 2.0 * neck_dz),
             (0.0, 0.5 + neck_turn, 0.0)),
        Part("cylinder", (0.003, 0.030), (-0.048 - grow + tail_tuck_x + tail_dx, 0.0, 0.045 + rise + tail_tuck_z + tail_dz),
             (0.0, tail_pitch, 0.0)),
    ]


def _crocodile(v: ShapeVariant) -> list[Part]:
    body, tail, legs = v.factor(0.85, 1.2), v.factor(0.85, 1.25), v.factor(0.8, 1.4)
    # How far the legs reach out sideways (their inner faces stay under the body); legs sprawled further
    # block the fingers closing on the low body.
    sprawl = v.factor(0.8, 1.15)
    tail_yaw = v.offset(-0.35, 0.35)  # the tail swung sideways about its root
    grow = 0.026 * (body - 1.0)
    rise = 0.010 * (legs - 1.0)
    tail_dx, tail_dy = _hinged_shift(0.016 * tail, math.pi + tail_yaw, 0.016, math.pi)
    tip_dx, tip_dy = _hinged_shift(0.038 + 0.032 * (tail - 1.0), math.pi + tail_yaw, 0.038, math.pi)
    leg_y = 0.020 + 0.006 * (sprawl - 1.0)
    return [
        Part("box", (0.026 * body, 0.015, 0.009), (0.0, 0.0, 0.013 + rise)),
        Part("box", (0.016, 0.010, 0.006), (0.040 + grow, 0.0, 0.010 + rise)),
        Part("sphere", (0.004,), (0.026 + grow, 0.007, 0.022 + rise)),
        Part("sphere", (0.004,), (0.026 + grow, -0.007, 0.022 + rise)),
        Part("box", (0.016 * tail, 0.009, 0.006), (-0.040 - grow + tail_dx, tail_dy, 0.010 + rise), (0.0, 0.0, tail_yaw)),
        Part("box", (0.008, 0.005, 0.004), (-0.062 - grow + tip_dx, tip_dy, 0.007 + rise), (0.0, 0.0, tail_yaw)),
        *[Part("box", (0.006, 0.006 * sprawl, 0.005 * legs), (sx * 0.018 * body, sy * leg_y, 0.005 * legs))
          for sx in (1, -1) for sy in (1, -1)],
    ]


def _turtle(v: ShapeVariant) -> list[Part]:
    long, wide, high = v.factor(0.85, 1.2), v.factor(0.85, 1.0), v.factor(0.85, 1.2)
    legs, head = v.factor(0.85, 1.4), v.factor(0.85, 1.2)  # shorter legs would sink the shell below the table
    grow = 0.040 * (long - 1.0)
    # Legs raise the shell; a taller shell's centre rises with its underside kept where the legs meet it.
    rise = 0.012 * (legs - 1.0) + 0.016 * (high - 1.0)
    return [
        Part("ellipsoid", (0.040 * long, 0.030 * wide, 0.016 * high), (0.0, 0.0, 0.018 + rise)),
        Part("sphere", (0.010 * head,), (0.046 + grow, 0.0, 0.016 + rise)),
        *[Part("cylinder", (0.007, 0.012 * legs), (sx * 0.024 * long, sy * 0.026 * wide, 0.006 * legs))
          for sx in (1, -1) for sy in (1, -1)],
        Part("capsule", (0.004, 0.006), (-0.042 - grow, 0.0, 0.010 + rise), ALONG_X),
    ]


def _dinosaur(v: ShapeVariant) -> list[Part]:
    body, legs, spread_y = v.factor(0.85, 1.2), v.factor(0.8, 1.3), v.factor(0.9, 1.2)
    neck_turn, tail_turn = v.offset(-0.3, 0.25), v.offset(-0.25, 0.3)
    grow = 0.028 * (body - 1.0)
    rise = 0.032 * (legs - 1.0)
    neck_pitch, tail_pitch = 0.7 + neck_turn, -1.2 + tail_turn
    neck_dz, neck_dx = _hinged_shift(0.0175, neck_pitch, 0.0175, 0.7)  # about the neck's foot on the body
    tail_dz, tail_dx = _hinged_shift(0.020, tail_pitch, 0.020, -1.2)  # about the tail's root
    return [
        Part("ellipsoid", (0.028 * body, 0.015, 0.016), (0.0, 0.0, 0.045 + rise)),
        *_legs(0.016 * body, 0.009 * spread_y, 0.006, 0.032 * legs),
        Part("capsule", (0.006, 0.035), (0.033 + grow + neck_dx, 0.0, 0.068 + rise + neck_dz), (0.0, neck_pitch, 0.0)),
        Part("ellipsoid", (0.011, 0.006, 0.006), (0.050 + grow + 2.0 * neck_dx, 0.0, 0.088 + rise + 2.0 * neck_dz)),
        Part("capsule", (0.006, 0.040), (-0.040 - grow + tail_dx, 0.0, 0.040 + rise + tail_dz), (0.0, tail_pitch, 0.0)),
        *[Part("box", (0.005, 0.002, 0.005), (dx * body, 0.0, 0.062 + rise)) for dx in (-0.012, 0.0, 0.012)],
    ]


def _banana(v: ShapeVariant) -> list[Part]:
    length, curl, thickness = v.factor(0.8, 1.25), v.factor(0.7, 1.15), v.factor(0.85, 1.05)
    # The same arc length bent over more or less of a circle: a tighter curl is a smaller bend radius.
    bend_radius, half_span, segments = 0.08 * length / curl, math.radians(38.0) * curl, 5
    parts = []
    step = 2.0 * half_span / segments
    for i in range(segments):
        theta = -half_span + (i + 0.5) * step
        radius = (0.015 if i in (0, segments - 1) else 0.019) * thickness
        chord = 2.0 * bend_radius * math.sin(step / 2.0)
        parts.append(Part("capsule", (radius, chord),
                          (bend_radius * math.sin(theta), bend_radius * (1.0 - math.cos(theta)), 0.019 * thickness),
                          (0.0, HALF_PI, theta)))
    return parts


def _mango(v: ShapeVariant) -> list[Part]:
    # Never wider than the canonical mango, which at the top of its scales is the gripper's 7 cm already;
    # its height follows its width, so that it stays flatter than wide and rests on its flat side.
    long, wide, flat = v.factor(0.85, 1.15), v.factor(0.85, 1.0), v.factor(0.9, 1.05)
    high = wide * flat
    return [Part("ellipsoid", (0.045 * long, 0.034 * wide, 0.031 * high), (0.0, 0.0, 0.031 * high)),
            Part("cylinder", (0.003, 0.006), (0.044 * long, 0.0, 0.036 * high), ALONG_X)]


def _lemon(v: ShapeVariant) -> list[Part]:
    long, girth, tips = v.factor(0.85, 1.2), v.factor(0.88, 1.12), v.factor(0.8, 1.2)
    axis_height = 0.025 * girth
    return [Part("ellipsoid", (0.034 * long, 0.025 * girth, 0.025 * girth), (0.0, 0.0, axis_height)),
            Part("capsule", (0.006 * tips, 0.006), (0.034 * long, 0.0, axis_height), ALONG_X),
            Part("capsule", (0.006 * tips, 0.006), (-0.034 * long, 0.0, axis_height), ALONG_X)]


def _ring(mid_radius: float, wall: float, height: float, segments: int, z0: float = 0.0) -> list[Part]:
    """A vertical tube of ``segments`` boxes standing on z = z0."""
    tangential = math.pi * mid_radius / segments * 1.05  # a little overlap closes the ring
    return [Part("box", (wall / 2.0, tangential, height / 2.0),
                 (mid_radius * math.cos(phi), mid_radius * math.sin(phi), z0 + height / 2.0), (0.0, 0.0, phi))
            for phi in (2.0 * math.pi * k / segments for k in range(segments))]


# Rings (tape, mug, bowl) are grasped across their wall, and are wider than 7 cm already: a variant is never wider.
def _tape(v: ShapeVariant, segments: int) -> list[Part]:
    # Close to the canonical roll, whose grasps the network learnt (a 7 mm wall slipped from the grip in a
    # trial); a thicker wall grows inwards.
    radius, wall, width = v.factor(0.92, 1.0), v.factor(0.9, 1.25), v.factor(0.85, 1.15)
    return _ring(0.040 * radius - 0.005 * (wall - 1.0), 0.010 * wall, 0.026 * width, segments)


def _mug(v: ShapeVariant, segments: int) -> list[Part]:
    tall = v.factor(0.8, 1.2)
    radius, wall, height, bottom = 0.036 * v.factor(0.85, 1.0), 0.005, 0.085 * tall, 0.006
    return [
        Part("cylinder", (radius, bottom), (0.0, 0.0, bottom / 2.0)),
        *_ring(radius - wall / 2.0, wall, height - bottom, segments, z0=bottom),
        Part("box", (0.008, 0.005, 0.004), (radius + 0.006, 0.0, 0.068 * tall)),  # the handle: two arms and a grip
        Part("box", (0.008, 0.005, 0.004), (radius + 0.006, 0.0, 0.022 * tall)),
        Part("box", (0.004, 0.005, 0.027 * tall), (radius + 0.012, 0.0, 0.045 * tall)),
    ]


def _bowl(v: ShapeVariant, segments: int) -> list[Part]:
    radius, wall, height, bottom = 0.048 * v.factor(0.8, 1.0), 0.005, 0.040 * v.factor(0.75, 1.4), 0.005
    return [Part("cylinder", (radius, bottom), (0.0, 0.0, bottom / 2.0)),
            *_ring(radius - wall / 2.0, wall, height - bottom, segments, z0=bottom)]


def _open_box(v: ShapeVariant) -> list[Part]:
    # The floor is thicker than the segmenter's foreground height (5 mm): a thinner one is the table to a camera.
    # Its narrow side is 7 cm at the top of its scales already: a variant is never wider.
    hx, hy, height = 0.045 * v.factor(0.85, 1.15), 0.032 * v.factor(0.85, 1.0), 0.040 * v.factor(0.75, 1.4)
    wall, floor = 0.004, 0.008
    walls_z = floor + (height - floor) / 2.0
    return [Part("box", (hx, hy, floor / 2.0), (0.0, 0.0, floor / 2.0)),
            Part("box", (wall / 2.0, hy, (height - floor) / 2.0), (hx - wall / 2.0, 0.0, walls_z)),
            Part("box", (wall / 2.0, hy, (height - floor) / 2.0), (-hx + wall / 2.0, 0.0, walls_z)),
            Part("box", (hx, wall / 2.0, (height - floor) / 2.0), (0.0, hy - wall / 2.0, walls_z)),
            Part("box", (hx, wall / 2.0, (height - floor) / 2.0), (0.0, -hy + wall / 2.0, walls_z))]


def _ball(_: ShapeVariant) -> list[Part]:
    """A ball's one proportion is its size, which its wide scale range (3-7 cm) draws already."""
    return [Part("sphere", (0.025,), (0.0, 0.0, 0.025))]


def _flat(v: ShapeVariant) -> list[Part]:
    # Never wider than the canonical one (7.2 cm at the top of its scales); never thinner than 9 mm, which
    # the segmenter's 5 mm foreground height still tells from the table.
    half_height = 0.005 * v.factor(0.9, 1.3)
    return [Part("box", (0.045 * v.factor(0.8, 1.2), 0.030 * v.factor(0.8, 1.0), half_height), (0.0, 0.0, half_height))]


def _tall(v: ShapeVariant) -> list[Part]:
    tall = v.factor(0.85, 1.12)
    return [Part("cylinder", (0.025 * v.factor(0.85, 1.15), 0.14 * tall), (0.0, 0.0, 0.07 * tall))]


def _tool(v: ShapeVariant) -> list[Part]:
    # The head stays as thick as the handle, so that both rest on the table; the handle-head joint stays at x = 0.03.
    thick, handle, head_long, head_wide = v.factor(0.8, 1.2), v.factor(0.8, 1.12), v.factor(0.8, 1.4), v.factor(0.7, 1.05)
    radius = 0.011 * thick
    handle_part = Part("cylinder", (radius, 0.100 * handle), (-0.020 - 0.050 * (handle - 1.0), 0.0, radius), ALONG_X)
    head_across = Part("box", (0.012 * head_long, 0.030 * head_wide, radius), (0.042 + 0.012 * (head_long - 1.0), 0.0, radius))
    return [handle_part, head_across]


def _bottle(v: ShapeVariant) -> list[Part]:
    girth, body, shoulder = v.factor(0.8, 1.1), v.factor(0.8, 1.2), v.factor(0.85, 1.15)
    neck, neck_girth = v.factor(0.7, 2.0), v.factor(0.85, 1.15)
    # The canonical shoulder stands 0.5 mm clear of the body; a variant's is seated into it.
    seat = v.offset(0.0015, 0.0025)
    axis_height = 0.030 * girth  # lying on its side
    body_back = 0.0425 * (body - 1.0)  # the body grows backwards from its shoulder
    neck_out = 0.014 * (neck - 1.0)
    return [
        Part("cylinder", (0.030 * girth, 0.085 * body), (-0.012 - body_back, 0.0, axis_height), ALONG_X),
        Part("cylinder", (0.020 * shoulder, 0.012), (0.037 - seat, 0.0, axis_height), ALONG_X),
        Part("cylinder", (0.013 * neck_girth, 0.014 * neck), (0.049 - seat + neck_out / 2.0, 0.0, axis_height), ALONG_X),
        Part("cylinder", (0.014 * neck_girth, 0.010), (0.060 - seat + neck_out, 0.0, axis_height), ALONG_X),
    ]


def _box(v: ShapeVariant) -> list[Part]:
    half_height = 0.022 * v.factor(0.85, 1.4)  # a box of under 3.5 cm, long and wide, came out of an empty grasp
    return [Part("box", (0.040 * v.factor(0.8, 1.25), 0.028 * v.factor(0.75, 1.1), half_height), (0.0, 0.0, half_height))]


ANIMAL_SCALES = (0.8, 0.95)
PRODUCE_SCALES = (0.9, 1.05)
MODELS: dict[str, ObjectModel] = {
    "horse": ObjectModel(_horse, 0.05, (0.50, 0.30, 0.15, 1.0), ANIMAL_SCALES),
    "crocodile": ObjectModel(_crocodile, 0.05, (0.15, 0.45, 0.15, 1.0), ANIMAL_SCALES),
    "turtle": ObjectModel(_turtle, 0.06, (0.10, 0.60, 0.60, 1.0), ANIMAL_SCALES),
    "dinosaur": ObjectModel(_dinosaur, 0.05, (0.55, 0.25, 0.70, 1.0), ANIMAL_SCALES),
    "banana": ObjectModel(_banana, 0.08, (0.95, 0.82, 0.25, 1.0), PRODUCE_SCALES),
    "mango": ObjectModel(_mango, 0.11, (0.95, 0.50, 0.10, 1.0), PRODUCE_SCALES),
    "lemon": ObjectModel(_lemon, 0.09, (0.85, 0.95, 0.20, 1.0), PRODUCE_SCALES),
    # A 10-sided collision ring keeps contacts cheap (16 segments made each physics step 8x slower); the looks
    # use 16, pybullet's limit of shapes per visual shape array (more are silently dropped).
    "tape": ObjectModel(partial(_tape, segments=10), 0.07, (0.93, 0.91, 0.83, 1.0), PRODUCE_SCALES,
                        build_visual=partial(_tape, segments=16)),
    "bottle": ObjectModel(_bottle, 0.10, (0.15, 0.35, 0.85, 1.0), PRODUCE_SCALES),
    "box": ObjectModel(_box, 0.10, (0.80, 0.15, 0.15, 1.0), PRODUCE_SCALES),
    # The household families, at plausible masses (a ceramic mug is heavier still: 0.3 kg and up).
    "mug": ObjectModel(partial(_mug, segments=10), 0.20, (0.92, 0.92, 0.88, 1.0), (0.9, 1.1),
                       build_visual=partial(_mug, segments=12)),
    "bowl": ObjectModel(partial(_bowl, segments=10), 0.15, (0.85, 0.75, 0.60, 1.0), (0.85, 1.05),
                        build_visual=partial(_bowl, segments=15)),
    "open_box": ObjectModel(_open_box, 0.06, (0.55, 0.45, 0.30, 1.0), (0.9, 1.1)),
    "ball": ObjectModel(_ball, 0.06, (0.95, 0.45, 0.10, 1.0), (0.6, 1.4)),
    "flat": ObjectModel(_flat, 0.05, (0.20, 0.20, 0.22, 1.0), (0.9, 1.2)),
    "tall": ObjectModel(_tall, 0.15, (0.62, 0.62, 0.62, 1.0), (0.85, 1.05)),
    "tool": ObjectModel(_tool, 0.08, (0.75, 0.10, 0.10, 1.0), (0.9, 1.1)),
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
                           rgba: tuple[float, float, float, float] | None = None, shape: int | None = None) -> int:
    """Build one object of ``category`` as a single rigid body at ``position`` / ``orientation`` (x, y, z, w),
    in shape variant ``shape`` (None: the canonical shape)."""
    if category not in MODELS:
        raise SceneError(f"unknown object category '{category}': use one of {', '.join(CATEGORIES + FAMILIES)} or '{SHAPE}'")
    model = MODELS[category]
    parts = list(model.parts(shape))
    volumes = np.array([p.volume for p in parts])
    centre = (volumes[:, None] * np.array([p.position for p in parts])).sum(0) / volumes.sum() * scale
    arrays, positions, orientations = _shape_arrays(parts, scale, centre)
    col = pybullet.createCollisionShapeArray(**arrays, collisionFramePositions=positions,
                                             collisionFrameOrientations=orientations, physicsClientId=client)
    if model.build_visual is not None:
        arrays, positions, orientations = _shape_arrays(list(model.visual_parts(shape)), scale, centre)
    vis = pybullet.createVisualShapeArray(**arrays, visualFramePositions=positions,
                                          visualFrameOrientations=orientations, physicsClientId=client)
    body = pybullet.createMultiBody(model.variant_mass(shape) * scale ** 3, col, vis, basePosition=list(position),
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

"""Shape variants: every category and family in seeded proportions that stay connected, graspable and resting;
the canonical shapes and the plain world's scenes exactly as before variants existed."""
import hashlib
import json
import math

import numpy as np
import pybullet
import pytest

from hardware.sim import CATEGORIES, FAMILIES, SimWorkcell, build_scene_spec
from hardware.sim.objects import MODELS, SHAPE, _shape_arrays, create_category_object
from hardware.sim.scenes import DROP_CLEARANCE, ObjectSpec, spawn_object
from hardware.sim.world import SimWorld

VARIANT_SEEDS = range(20)
GRIPPER_ROOM = 0.07  # m: the narrow side that fits the 12 cm opening with room to spare
TOUCHING = 1e-4  # m: canonical parts meet flush (a ring on its floor, a tool's head on its handle)
# Computed before shape variants existed (at 9e00905): the canonical models' parts, looks and masses, and these
# plain scenes' specs.
CANONICAL_MODELS_SHA256 = "7a2024bc0d57fa8b39d4a4a198c64f64f33bddec2ee3ec8c81fbd88e2bd174eb"
PLAIN_SCENES = [("single", s, None) for s in range(4)] + [
    ("cluttered", 0, None), ("cluttered", 1, None), ("stacked", 0, None), ("stacked", 1, None),
    ("cluttered", 11, "lemon"), ("single", 5, "mug"), ("stacked", 7, SHAPE)]
PLAIN_SCENES_SHA256 = "be5a90311db5cc3a747bb6f6cc24bf49e45502c21190d768dea5a0eb9f4cdd3e"


def _bounds(parts) -> tuple[np.ndarray, np.ndarray]:
    """The exact axis-aligned bounds of the parts (true ellipsoids, not their meshes) in the model frame."""
    lows, highs = [], []
    for p in parts:
        R = np.array(pybullet.getMatrixFromQuaternion(pybullet.getQuaternionFromEuler(p.rpy))).reshape(3, 3)
        s = np.array(p.size)
        if p.kind == "box":
            half = np.abs(R) @ s
        elif p.kind in ("cylinder", "capsule"):
            axis = R[:, 2]
            across = s[0] if p.kind == "capsule" else s[0] * np.sqrt(np.clip(1.0 - axis ** 2, 0.0, 1.0))
            half = np.abs(axis) * s[1] / 2.0 + across
        elif p.kind == "sphere":
            half = np.full(3, s[0])
        else:
            half = np.sqrt((R * s) ** 2 @ np.ones(3))
        lows.append(np.array(p.position) - half)
        highs.append(np.array(p.position) + half)
    return np.min(lows, axis=0), np.max(highs, axis=0)


def _loose_parts(client: int, parts) -> list[int]:
    """Indices of the parts not joined to the first one through parts that touch (pybullet's own shapes)."""
    bodies = []
    for part in parts:
        arrays, positions, orientations = _shape_arrays([part], 1.0, np.zeros(3))
        shape = pybullet.createCollisionShapeArray(**arrays, collisionFramePositions=positions,
                                                   collisionFrameOrientations=orientations, physicsClientId=client)
        bodies.append(pybullet.createMultiBody(0.0, shape, physicsClientId=client))
    joined, frontier = {0}, [0]
    while frontier:
        i = frontier.pop()
        for j in set(range(len(parts))) - joined:
            if pybullet.getClosestPoints(bodies[i], bodies[j], TOUCHING, physicsClientId=client):
                joined.add(j)
                frontier.append(j)
    for body in bodies:
        pybullet.removeBody(body, physicsClientId=client)
    return sorted(set(range(len(parts))) - joined)


@pytest.fixture(scope="module")
def client():
    client = pybullet.connect(pybullet.DIRECT)
    yield client
    pybullet.disconnect(client)


def test_the_canonical_shapes_are_those_before_shape_variants():
    text = "\n".join(f"{n} {m.parts()!r} {m.visual_parts()!r} {m.variant_mass()!r}" for n, m in MODELS.items())
    assert hashlib.sha256(text.encode()).hexdigest() == CANONICAL_MODELS_SHA256


def test_the_plain_world_scenes_are_those_before_shape_variants():
    build_scene_spec.cache_clear()
    specs = [build_scene_spec(name, seed, category=category) for name, seed, category in PLAIN_SCENES]
    assert all(o.shape is None for spec in specs for o in spec.objects)
    text = json.dumps([spec.to_json() for spec in specs], sort_keys=True)
    assert hashlib.sha256(text.encode()).hexdigest() == PLAIN_SCENES_SHA256


@pytest.mark.parametrize("name", CATEGORIES + FAMILIES)
def test_variants_stay_joined_graspable_and_their_class(client, name):
    model = MODELS[name]
    canonical = model.parts()
    low, high = _bounds(canonical)
    canonical_extent = high - low
    top = model.scale_range[1]
    # Rings, the mango, the open box, the flat object and the ball are wider than the room at their top scale
    # already: their variants are never wider than the canonical shape.
    narrow_limit = max(GRIPPER_ROOM, min(canonical_extent[:2]) * top)
    extents = []
    for seed in VARIANT_SEEDS:
        parts = model.parts(seed)
        assert parts == model.parts(seed) and model.visual_parts(seed) == model.visual_parts(seed)
        # The finer looks of the rings are drawn in the same proportions as their collision parts.
        assert np.allclose(_bounds(model.visual_parts(seed)), _bounds(parts), atol=0.003)
        assert not _loose_parts(client, parts), f"{name} variant {seed}: parts {_loose_parts(client, parts)} apart"
        low, high = _bounds(parts)
        extent = high - low
        assert low[2] == pytest.approx(0.0, abs=1e-9), f"{name} variant {seed} does not rest on z = 0"
        assert min(extent[:2]) * top <= narrow_limit + 1e-9, f"{name} variant {seed}: narrow side {min(extent[:2]):.3f} m"
        assert 0.75 <= max(extent) / max(canonical_extent) <= 1.3 and max(extent) <= 0.16
        extents.append(extent)
        if name != "ball":  # a ball's one proportion, its size, is drawn by its scale
            changed = sum(np.abs(np.subtract(a.size, b.size)).sum() + np.abs(np.subtract(a.position, b.position)).sum()
                          for a, b in zip(parts, canonical))
            assert changed > 0.0005, f"{name} variant {seed} is the canonical shape"
        assert model.variant_mass(seed) / model.mass == pytest.approx(
            sum(p.volume for p in parts) / sum(p.volume for p in canonical), rel=1e-12)
    if name != "ball":  # the variants' sizes differ measurably
        assert np.ptp(extents, axis=0).max() > 0.005


def test_variants_of_every_model_come_to_rest_upright_where_they_are_put_down():
    world = SimWorld(with_table=False)
    try:
        c = world.client
        ground = pybullet.createMultiBody(0.0, pybullet.createCollisionShape(
            pybullet.GEOM_BOX, halfExtents=[3.0, 3.0, 0.05], physicsClientId=c), basePosition=[0, 0, -0.05],
            physicsClientId=c)
        pybullet.changeDynamics(ground, -1, lateralFriction=float(world.physics["lateral_friction"]), physicsClientId=c)
        placed = {}
        for i, name in enumerate(CATEGORIES + FAMILIES):
            for seed in range(5):
                xy = (0.25 * i - 2.0, 0.25 * seed)
                body = create_category_object(c, name, (*xy, 0.5), (0, 0, 0, 1), MODELS[name].scale_range[1], shape=seed)
                lowest = pybullet.getAABB(body, -1, physicsClientId=c)[0][2]
                pybullet.resetBasePositionAndOrientation(body, (*xy, 0.5 - lowest + DROP_CLEARANCE), (0, 0, 0, 1),
                                                         physicsClientId=c)
                world.apply_contact_friction(body)
                placed[(name, seed)] = (body, np.array(xy))
        world.step(world.rate_hz)
        for (name, seed), (body, xy) in placed.items():
            position, orientation = pybullet.getBasePositionAndOrientation(body, physicsClientId=c)
            linear, angular = pybullet.getBaseVelocity(body, physicsClientId=c)
            up = np.array(pybullet.getMatrixFromQuaternion(orientation)).reshape(3, 3)[2, 2]
            assert np.linalg.norm(linear) < 0.005 and np.linalg.norm(angular) < 0.05, f"{name} {seed} still moves"
            assert math.degrees(math.acos(min(1.0, up))) < 10.0, f"{name} {seed} tipped over"
            assert np.linalg.norm(np.array(position[:2]) - xy) < 0.01, f"{name} {seed} rolled away"
    finally:
        world.close()


def test_a_body_is_built_in_its_variant_with_its_mass():
    world = SimWorld(with_table=False)
    try:
        sizes, masses = {}, {}
        for shape in (None, 3, 4):
            body = create_category_object(world.client, "banana", (0, 0, 0.5), (0, 0, 0, 1), 1.0, shape=shape)
            low, high = pybullet.getAABB(body, -1, physicsClientId=world.client)
            sizes[shape] = np.subtract(high, low)
            masses[shape] = pybullet.getDynamicsInfo(body, -1, physicsClientId=world.client)[0]
        assert np.abs(sizes[3] - sizes[None]).max() > 0.003 and np.abs(sizes[3] - sizes[4]).max() > 0.003
        for shape in (None, 3, 4):
            assert masses[shape] == pytest.approx(MODELS["banana"].variant_mass(shape))
    finally:
        world.close()


@pytest.mark.parametrize("name", ["single", "cluttered", "stacked"])
def test_randomised_scenes_draw_a_variant_per_procedural_object_and_settle(name):
    build_scene_spec.cache_clear()
    scenes = [build_scene_spec(name, seed, shape_variants=True) for seed in range(4)]  # each passed the settle check
    for spec in scenes:
        assert all((o.shape is None) == (o.category == SHAPE) for o in spec.objects)
    assert len({o.shape for spec in scenes for o in spec.objects} - {None}) == sum(
        o.category != SHAPE for spec in scenes for o in spec.objects)
    build_scene_spec.cache_clear()
    assert build_scene_spec(name, 0, shape_variants=True) == scenes[0]
    with SimWorkcell(scenes[-1], depth_noise=False, camera_size=(64, 48)) as cell:  # and stay put beside the robot
        cell.robot.advance(0.5)
        for obj in cell.objects:
            assert np.linalg.norm(cell.object_pose(obj)[:3, 3] - obj.spec.position) < 0.005, obj.name


def test_a_scene_object_is_put_down_in_its_variant():
    world = SimWorld()
    try:
        extents = []
        for shape in (None, 11):
            body = spawn_object(world.client, ObjectSpec("bottle", (0.0, -0.45, None), shape=shape))
            low, high = pybullet.getAABB(body, -1, physicsClientId=world.client)
            extents.append(np.subtract(high, low))
        assert np.abs(extents[0] - extents[1]).max() > 0.002
    finally:
        world.close()

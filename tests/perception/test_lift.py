"""Lifting an image grasp to a top-down GraspPose in the base frame."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from perception.bench import synthetic_box_scene
from perception.errors import PerceptionError
from perception.lift import LiftParams, lift_grasp, pixels_for_distance
from perception.types import Grasp2D

CENTRE_XY = (0.02, -0.44)


def project(frame, point_base):
    T_camera_base = np.linalg.inv(frame.T_base_camera)
    p = T_camera_base[:3, :3] @ np.asarray(point_base) + T_camera_base[:3, 3]
    return frame.K[0, 0] * p[0] / p[2] + frame.K[0, 2], frame.K[1, 1] * p[1] / p[2] + frame.K[1, 2], p[2]


def image_angle_of_yaw(frame, yaw, at):
    """Image angle (from +u towards +v) of a base-frame direction of yaw ``yaw`` through ``at``."""
    a = project(frame, at)
    b = project(frame, np.asarray(at) + 0.01 * np.array([math.cos(yaw), math.sin(yaw), 0.0]))
    return math.atan2(b[1] - a[1], b[0] - a[0])


@pytest.fixture(scope="module")
def scene():
    return synthetic_box_scene(0, size=(0.06, 0.035, 0.05), yaw=0.5, centre_xy=CENTRE_XY)


def test_pose_is_top_down_at_half_height_with_yaw_and_opening_from_the_image(scene):
    frame, box = scene
    top = (*CENTRE_XY, 0.05)
    u, v, z_cam = project(frame, top)
    closing_yaw = 0.5 + math.pi / 2 - math.pi  # across the box, wrapped to (-pi/2, pi/2]
    angle = image_angle_of_yaw(frame, closing_yaw, top)
    width_px = 40.0
    pose = lift_grasp(Grasp2D((u, v), angle, width_px, 0.9), frame, box)
    R = pose.T_base_grasp[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-9)  # approach straight down
    assert abs(R[2, 0]) < 1e-9  # closing axis in the table plane
    assert pose.yaw == pytest.approx(closing_yaw, abs=math.radians(0.5))
    np.testing.assert_allclose(pose.position[:2], CENTRE_XY, atol=0.003)
    assert pose.position[2] == pytest.approx(0.025, abs=0.004)  # half of the 5 cm box below its top
    assert pose.opening == pytest.approx(width_px * z_cam / frame.K[0, 0], rel=0.02)


def test_depth_holes_and_outliers_at_the_centre_do_not_move_the_grasp(scene):
    frame, box = scene
    u, v, _ = project(frame, (*CENTRE_XY, 0.05))
    clean = lift_grasp(Grasp2D((u, v), 0.3, 40.0, 0.9), frame, box)
    depth = frame.depth.copy()
    ui, vi = int(round(u)), int(round(v))
    depth[vi - 2:vi + 3, ui - 2:ui + 3] = 0.0
    depth[vi - 3, ui - 3], depth[vi + 3, ui + 3] = 0.2, np.nan
    holed = dataclasses.replace(frame, depth=depth)
    pose = lift_grasp(Grasp2D((u, v), 0.3, 40.0, 0.9), holed, box)
    np.testing.assert_allclose(pose.position, clean.position, atol=0.003)
    depth[vi - 20:vi + 21, ui - 20:ui + 21] = 0.0
    with pytest.raises(PerceptionError) as info:
        lift_grasp(Grasp2D((u, v), 0.3, 40.0, 0.9), dataclasses.replace(frame, depth=depth), box)
    assert info.value.reason == "no_depth"


def test_opening_is_clipped_and_tall_objects_are_grasped_at_most_the_finger_depth_below_the_top():
    frame, box = synthetic_box_scene(1, size=(0.05, 0.04, 0.20), yaw=0.0, centre_xy=CENTRE_XY, depth_noise=False)
    u, v, _ = project(frame, (*CENTRE_XY, 0.20))
    pose = lift_grasp(Grasp2D((u, v), 0.0, 400.0, 0.9), frame, box, max_opening=0.08)
    assert pose.opening == pytest.approx(0.08)
    assert pose.position[2] == pytest.approx(0.20 - 0.04, abs=0.003)
    no_mask = lift_grasp(Grasp2D((u, v), 0.0, 40.0, 0.9), frame)  # table plane z = 0 as the support
    assert no_mask.position[2] == pytest.approx(0.20 - 0.04, abs=0.003)


def test_pixels_for_distance_matches_the_camera_scale(scene):
    frame, box = scene
    u, v, z_cam = project(frame, (*CENTRE_XY, 0.05))
    assert pixels_for_distance(frame, (u, v), 0.12, box) == pytest.approx(0.12 * frame.K[0, 0] / z_cam, rel=0.01)
    with pytest.raises(PerceptionError) as info:
        lift_grasp(Grasp2D((-5.0, v), 0.0, 40.0, 0.9), frame)
    assert info.value.reason == "bad_grasp"


def test_a_grasp_without_width_is_refused_as_a_bad_grasp(scene):
    """The width map is clipped at 0; an opening of 0 m used to reach the planner, which refused it."""
    frame, box = scene
    u, v, _ = project(frame, (*CENTRE_XY, 0.05))
    with pytest.raises(PerceptionError) as info:
        lift_grasp(Grasp2D((u, v), 0.0, 0.0, 0.9), frame, box)
    assert info.value.reason == "bad_grasp"
    assert lift_grasp(Grasp2D((u, v), 0.0, 2.0, 0.9), frame, box).opening > 0


def test_an_object_lying_on_another_is_grasped_above_the_lower_one_and_placed_by_its_centre():
    """The stacked scene where the table-based support sent the fingers 1 cm into the box underneath."""
    import pybullet

    from hardware.sim import SimWorkcell, build_scene_spec

    with SimWorkcell(build_scene_spec("stacked", 201000, category="crocodile"), seed=201000) as cell:
        frame = cell.robot.camera.capture()
        top = next(o for o in cell.objects if o.category == "crocodile")
        below = next(o for o in cell.objects if o.category == "box")
        mask = cell.segmentation() == top.id
        vs, us = np.nonzero(mask)
        (lo_top, hi_top), (_, hi_below) = (pybullet.getAABB(o.body_id, -1, physicsClientId=cell.client) for o in (top, below))
        assert lo_top[2] > 0.03  # the crocodile does lie on the box
        pose = lift_grasp(Grasp2D((float(us.mean()), float(vs.mean())), math.pi / 2, 55.0, 0.9), frame, mask)
    assert hi_below[2] < pose.position[2] < hi_top[2]
    np.testing.assert_allclose(pose.target_center[:2], [(lo_top[0] + hi_top[0]) / 2, (lo_top[1] + hi_top[1]) / 2], atol=0.02)


def test_a_grasp_whose_finger_would_land_on_a_taller_neighbour_turns_until_both_fingers_land_clear():
    """Cluttered scene: a flat turtle with a 9 cm horse beside it; a wide grasp along it puts a finger on the
    horse at every opening; turned about its centre, the fingers reach down beside the turtle."""
    from hardware.sim import SimWorkcell, build_scene_spec

    with SimWorkcell(build_scene_spec("cluttered", 102003, category="turtle"), seed=102003) as cell:
        frame = cell.robot.camera.capture()
        turtle = next(o for o in cell.objects if o.category == "turtle")
        mask = cell.segmentation() == turtle.id
        blocked = Grasp2D((430.0, 227.0), math.radians(10), 70.0, 0.9)
        with pytest.raises(PerceptionError) as info:
            lift_grasp(blocked, frame, mask, params=LiftParams(turn_step=math.pi))  # no turn
        turned = lift_grasp(blocked, frame, mask)
        narrow = lift_grasp(Grasp2D((436.0, 215.0), math.radians(10), 49.0, 0.9), frame, mask)
    assert info.value.reason == "fingers_blocked"
    assert turned.image_grasp.center == blocked.center
    assert math.radians(14) < abs(math.remainder(turned.image_grasp.angle - blocked.angle, math.pi)) <= math.pi / 2
    assert turned.position[2] < 0.03  # below the turtle's 3.2 cm top
    assert narrow.position[2] < 0.03
    assert narrow.image_grasp.angle == pytest.approx(math.radians(10))  # a narrower opening clears it: not turned


def with_tall_patch(frame, centre_xy, half_size: float, height: float):
    """The frame with a square block ``height`` tall standing at ``centre_xy`` (top face only, ray-cast)."""
    h, w = frame.depth.shape
    us, vs = np.meshgrid(np.arange(w), np.arange(h))
    rays = np.stack([(us - frame.K[0, 2]) / frame.K[0, 0], (vs - frame.K[1, 2]) / frame.K[1, 1], np.ones((h, w))], -1)
    R, t = frame.T_base_camera[:3, :3], frame.T_base_camera[:3, 3]
    along = rays @ R.T
    z_cam = (height - t[2]) / along[..., 2]
    points = along * z_cam[..., None] + t
    on_top = (np.abs(points[..., 0] - centre_xy[0]) <= half_size) & (np.abs(points[..., 1] - centre_xy[1]) <= half_size)
    depth = frame.depth.copy()
    depth[on_top] = z_cam[on_top]
    return dataclasses.replace(frame, depth=depth)


@pytest.mark.parametrize("gap, narrowed", [(0.04, True), (0.02, False)])
def test_a_neighbour_within_the_opening_narrows_it_or_turns_the_grasp(scene, gap, narrowed):
    """A 9 cm block beside the 3.5 cm wide box: a 9 cm opening would put a finger on it. Beyond the
    narrowest opening (box plus clearance) the grasp closes in; right beside the box it turns about its
    centre, towards the box's long side, until both fingers land clear (refused where it may not turn)."""
    frame, box = scene
    closing_yaw = 0.5 + math.pi / 2 - math.pi
    direction = np.array([math.cos(closing_yaw), math.sin(closing_yaw)])
    block = with_tall_patch(frame, np.asarray(CENTRE_XY) + (gap + 0.01) * direction, 0.01, 0.09)
    top = (*CENTRE_XY, 0.05)
    u, v, z_cam = project(frame, top)
    grasp = Grasp2D((u, v), image_angle_of_yaw(frame, closing_yaw, top), 0.09 * frame.K[0, 0] / z_cam, 0.9)
    assert lift_grasp(grasp, frame, box).opening == pytest.approx(0.09, rel=0.03)  # no block: as asked
    if narrowed:
        pose = lift_grasp(grasp, block, box)
        assert 0.035 + 2 * 0.008 - 0.003 <= pose.opening <= 0.075
        assert pose.position[2] == pytest.approx(0.025, abs=0.004)
    else:
        pose = lift_grasp(grasp, block, box)
        turn = abs(math.remainder(pose.image_grasp.angle - grasp.angle, math.pi))
        assert math.radians(14) < turn <= math.pi / 2
        assert pose.position[2] == pytest.approx(0.025, abs=0.004)  # half-way down the box: the fingers reach it
        with pytest.raises(PerceptionError) as info:
            lift_grasp(grasp, block, box, params=LiftParams(turn_step=math.pi))  # no turn
        assert info.value.reason == "fingers_blocked"


def test_a_plate_thinner_than_the_finger_depth_is_gripped_just_above_the_table_unless_a_neighbour_blocks_it():
    """A 1 cm plate: the table under the fingers is less than min_finger_depth below its top, but it is the
    plate's own support, so the fingers close at min_clearance; a 9 cm block beside it still refuses the grasp,
    at every turn (the table beside the plate is never min_finger_depth below its top)."""
    frame, plate = synthetic_box_scene(0, size=(0.09, 0.06, 0.01), yaw=0.0, centre_xy=CENTRE_XY)
    top = (*CENTRE_XY, 0.01)
    u, v, z_cam = project(frame, top)
    grasp = Grasp2D((u, v), image_angle_of_yaw(frame, math.pi / 2, top), 0.09 * frame.K[0, 0] / z_cam, 0.9)
    params = LiftParams(min_clearance=0.005)
    pose = lift_grasp(grasp, frame, plate, params=params)
    assert pose.position[2] == pytest.approx(0.005, abs=0.003)
    block = with_tall_patch(frame, np.asarray(CENTRE_XY) + (0.0, 0.04), 0.01, 0.09)
    with pytest.raises(PerceptionError) as info:
        lift_grasp(grasp, block, plate, params=params)
    assert info.value.reason == "fingers_blocked"



def test_a_grasp_centred_on_an_open_boxs_floor_becomes_the_whole_box_grasp_and_a_mugs_stays_refused():
    """The box's walls are 4 mm thick: a grasp across its middle closes on the walls from outside, across the
    narrow side. A mug's floor grasp keeps the refusal: its round wall slips out of a whole-object grasp."""
    from hardware.sim import ObjectSpec, SceneSpec, SimWorkcell

    yaw = 0.4  # the canonical open box: 9 cm along its x axis, 6.4 cm along y, 4 cm tall
    box_spec = ObjectSpec("open_box", (0.02, -0.46, None), (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)))
    with SimWorkcell(SceneSpec("containers", 0, (box_spec, ObjectSpec("mug", (-0.12, -0.38, None)))), seed=3) as cell:
        frame = cell.camera.capture()
        ids = cell.segmentation()
        box, mug = cell.objects
        T_box, T_mug = cell.object_pose(box), cell.object_pose(mug)
    floor_u, floor_v, _ = project(frame, [*T_box[:2, 3], 0.008])
    # A diagonal grasp of the floor, 40 px wide, as the network gives it.
    pose = lift_grasp(Grasp2D((floor_u + 3.0, floor_v - 2.0), math.radians(35), 40.0, 0.9), frame, ids == box.id)
    assert abs(float(pose.T_base_grasp[:2, 0] @ T_box[:2, 1])) > math.cos(math.radians(5))  # across the narrow side
    np.testing.assert_allclose(pose.position[:2], T_box[:2, 3], atol=0.005)  # through its middle
    assert 0.015 < pose.position[2] < 0.03  # below the 4 cm rim, well above the 8 mm floor
    assert 0.064 < pose.opening < 0.064 + 2 * LiftParams().finger_clearance + 0.01
    middle_u, middle_v, _ = project(frame, [*T_box[:2, 3], 0.04])
    np.testing.assert_allclose(pose.image_grasp.center, (middle_u, middle_v), atol=4.0)  # the grasp it executes

    mug_u, mug_v, _ = project(frame, [*T_mug[:2, 3], 0.006])
    with pytest.raises(PerceptionError) as info:
        lift_grasp(Grasp2D((mug_u, mug_v), 0.0, 90.0, 0.9), frame, ids == mug.id)  # across the whole mug
    assert info.value.reason == "fingers_blocked"


def plate_scene(neighbour: bool):
    """A 9 x 6 cm plate, 1 cm thick, turned 0.3 rad, alone or with a 10 cm tall object 2 cm beside a long side."""
    from hardware.sim import ObjectSpec, SceneSpec, SimWorkcell

    yaw = 0.3
    objects = [ObjectSpec("flat", (0.0, -0.45, None), (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)))]
    if neighbour:  # beyond the plate's +y side, where a finger of the grasp across it goes down
        side = np.array([-math.sin(yaw), math.cos(yaw)])
        objects.append(ObjectSpec("tall", (*(np.array([0.0, -0.45]) + 0.058 * side), None)))
    with SimWorkcell(SceneSpec("plate", 0, tuple(objects)), seed=3) as cell:
        frame, ids = cell.camera.capture(), cell.segmentation()
        plate = cell.objects[0]
        return frame, ids == plate.id, cell.object_pose(plate)


def test_a_plate_is_grasped_across_its_narrow_side_through_its_middle_and_beside_a_neighbour_as_given():
    frame, mask, T_plate = plate_scene(neighbour=False)
    end_u, end_v, _ = project(frame, [*(T_plate[:2, 3] + 0.03 * T_plate[:2, 0]), 0.01])  # near one end
    grasp = Grasp2D((end_u, end_v), math.radians(-20), 60.0, 0.9)
    pose = lift_grasp(grasp, frame, mask)
    assert abs(float(pose.T_base_grasp[:2, 0] @ T_plate[:2, 1])) > math.cos(math.radians(5))  # across the narrow side
    np.testing.assert_allclose(pose.position[:2], T_plate[:2, 3], atol=0.005)  # through its middle
    assert 0.06 < pose.opening < 0.06 + 2 * LiftParams().finger_clearance + 0.01

    frame, mask, T_plate = plate_scene(neighbour=True)
    end_u, end_v, _ = project(frame, [*(T_plate[:2, 3] + 0.03 * T_plate[:2, 0]), 0.01])
    along = image_angle_of_yaw(frame, math.atan2(T_plate[1, 0], T_plate[0, 0]), T_plate[:3, 3])
    given = lift_grasp(Grasp2D((end_u, end_v), along, 40.0, 0.9), frame, mask)  # along the plate, away from the neighbour
    np.testing.assert_allclose(given.position[:2], T_plate[:2, 3] + 0.03 * T_plate[:2, 0], atol=0.006)
    assert abs(float(given.T_base_grasp[:2, 0] @ T_plate[:2, 0])) > math.cos(math.radians(5))  # the grasp as given
    assert given.image_grasp == Grasp2D((end_u, end_v), along, 40.0, 0.9)

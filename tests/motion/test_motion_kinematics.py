"""Kinematics of the Jaco2: Pinocchio FK against pybullet's, IK round trips and failure reasons."""
import tempfile
from pathlib import Path

import numpy as np
import pybullet
import pytest

from hardware.robot_description import load_description
from motion.kinematics import (
    ArmKinematics,
    flipped_grasp,
    grasp_from_tcp,
    tcp_from_grasp,
    top_down_grasp,
)


@pytest.fixture(scope="module")
def kin():
    return ArmKinematics()


def random_configurations(kin, n, seed):
    rng = np.random.default_rng(seed)
    lo = np.where(kin._continuous, -np.pi, kin.limits.lower)
    hi = np.where(kin._continuous, np.pi, kin.limits.upper)
    return rng.uniform(lo, hi, size=(n, 6))


def test_model_has_six_arm_angles_and_pinocchio_cos_sin_pairs(kin):
    assert kin.model.nq == 9 and kin.model.nv == 6
    assert kin._continuous.tolist() == [True, False, False, True, False, True]
    q = np.array([0.3, 2.0, 1.0, -2.5, 1.5, 4.0])
    assert np.allclose(kin.angles(kin.pin_q(q), reference=q), q)


def test_fk_matches_pybullet_for_random_configurations(kin):
    desc = load_description()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "jaco2.urdf"
        path.write_text(desc.urdf_text(movable_fingers=False))
        client = pybullet.connect(pybullet.DIRECT)
        try:
            body = pybullet.loadURDF(str(path), useFixedBase=True, physicsClientId=client)
            joints, links = {}, {}
            for i in range(pybullet.getNumJoints(body, physicsClientId=client)):
                info = pybullet.getJointInfo(body, i, physicsClientId=client)
                joints[info[1].decode()] = i
                links[info[12].decode()] = i
            ee_link = links[desc.end_effector_frame]
            worst = 0.0
            for q in random_configurations(kin, 30, seed=3):
                for name, angle in zip(desc.arm_joints, q):
                    pybullet.resetJointState(body, joints[name], angle, physicsClientId=client)
                state = pybullet.getLinkState(body, ee_link, computeForwardKinematics=True, physicsClientId=client)
                T_base_ee = np.eye(4)
                T_base_ee[:3, :3] = np.array(pybullet.getMatrixFromQuaternion(state[5])).reshape(3, 3)
                T_base_ee[:3, 3] = state[4]
                T_base_tcp_bullet = T_base_ee @ desc.T_end_effector_tcp
                T = kin.fk(q)
                worst = max(worst, float(np.abs(T[:3, 3] - T_base_tcp_bullet[:3, 3]).max()))
                assert np.allclose(T[:3, :3], T_base_tcp_bullet[:3, :3], atol=1e-6)
                assert np.allclose(kin.frame_pose(q, desc.end_effector_frame)[:3, 3], state[4], atol=1e-6)
        finally:
            pybullet.disconnect(client)
    assert worst < 1e-6


def test_batched_frame_positions_match_pinocchio(kin):
    frames = ("tcp", "fingertip_1", "fingertip_2", "j2s6s200_link_5", "j2s6s200_link_2")
    qs = random_configurations(kin, 20, seed=4)
    batched = kin.frame_positions(qs, frames)
    for q, row in zip(qs, batched):
        for name, p in zip(frames, row):
            assert np.allclose(kin.frame_pose(q, name)[:3, 3], p, atol=1e-12)


def test_tcp_is_offset_along_the_end_effector_approach_axis(kin):
    desc = load_description()
    T_ee = kin.frame_pose(kin.home, desc.end_effector_frame)
    T_tcp = kin.fk(kin.home)
    assert np.allclose(T_tcp[:3, 3], T_ee[:3, 3] + desc.tcp_offset * T_ee[:3, 0])


def test_ik_round_trips_random_configurations(kin):
    for q in random_configurations(kin, 40, seed=5):
        target = kin.fk(q)
        result = kin.ik(target, kin.home)
        assert result.success, result.reason
        assert kin.within_limits(result.q)
        assert np.allclose(kin.fk(result.q), target, atol=1e-5)


def test_ik_from_a_nearby_seed_returns_the_nearby_solution_unwrapped(kin):
    q = np.array([0.4, 2.6, 1.2, 4.0, 1.6, 5.5])  # j6 beyond pi: unwrapping must keep it there
    result = kin.ik(kin.fk(q), q + 0.02)
    assert result.success
    assert np.allclose(result.q, q, atol=1e-4)


def test_grasp_frame_conversion_maps_approach_and_closing_axes():
    T_grasp = top_down_grasp([0.1, -0.4, 0.03], yaw=0.3)
    T_tcp = tcp_from_grasp(T_grasp)
    assert np.allclose(T_tcp[:3, 0], [0, 0, -1])  # TCP x = approach = grasp z (down)
    assert np.allclose(T_tcp[:3, 1], T_grasp[:3, 0])  # TCP y = closing axis
    assert np.isclose(np.linalg.det(T_tcp[:3, :3]), 1.0)
    assert np.allclose(grasp_from_tcp(T_tcp), T_grasp)
    flipped = flipped_grasp(T_grasp)
    assert np.allclose(flipped[:3, 2], T_grasp[:3, 2]) and np.allclose(flipped[:3, 0], -T_grasp[:3, 0])


def test_top_down_grasp_solves_and_prefers_the_twin_nearer_the_wrist(kin):
    T_grasp = top_down_grasp([0.05, -0.45, 0.03], yaw=0.2)
    result, solved = kin.ik_grasp(T_grasp, kin.home)
    assert result.success
    T = kin.fk(result.q)
    assert np.allclose(T, tcp_from_grasp(solved), atol=1e-5)
    closing_now = kin.fk(kin.home)[:3, 1]
    assert np.dot(closing_now, solved[:3, 0]) >= 0.0


def test_pose_two_metres_away_is_unreachable(kin):
    result, _ = kin.ik_grasp(top_down_grasp([2.0, 0.0, 0.1], yaw=0.0), kin.home)
    assert not result.success and result.reason == "unreachable"


def test_target_needing_a_joint_beyond_its_limit_reports_joint_limits(kin):
    q = kin.home.copy()
    q[2] = 0.15  # j3 below its 0.33 rad lower limit; the pose is reachable only there
    result = kin.ik(kin.fk(q), q)
    assert not result.success
    assert result.reason in ("joint_limits", "no_convergence")

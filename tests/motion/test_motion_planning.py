"""Pick-and-place planning: plan structure, checked limits, straight lines, failure reasons."""
import numpy as np
import pytest

from hardware.robot_description import load_description
from hardware.types import JointTrajectory
from motion.errors import PlanningError
from motion.kinematics import flipped_grasp, tcp_from_grasp, top_down_grasp
from motion.planning import CHECK_FRAMES, PHASES, PickAndPlacePlanner

STEP_ORDER = [
    ("open", "pick"), ("pre_grasp", "pick"), ("approach", "pick"), ("close", "pick"),
    ("lift", "lift"), ("transfer", "carry"), ("release", "place"), ("retreat", "place"), ("home", "place"),
]


@pytest.fixture(scope="module")
def planner():
    return PickAndPlacePlanner()


def random_grasps(n, seed):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        x, y = rng.uniform([-0.15, -0.60], [0.15, -0.30])
        yield top_down_grasp([x, y, rng.uniform(0.01, 0.05)], rng.uniform(-np.pi, np.pi))


def trajectories(plan):
    return [(s.name, s.trajectory) for s in plan.steps if s.trajectory is not None]


def test_plan_has_the_pick_lift_carry_place_steps_in_order(planner):
    plan = planner.plan(planner.home, top_down_grasp([0.05, -0.45, 0.02], 0.3), opening=0.08)
    assert [(s.name, s.phase) for s in plan.steps] == STEP_ORDER
    assert {s.phase for s in plan.steps} == set(PHASES)
    for step in plan.steps:
        assert (step.trajectory is None) != (step.gripper is None)
    assert plan.step("open").gripper.action == "open" and plan.step("open").gripper.width == pytest.approx(0.08)
    assert plan.step("close").gripper.action == "close" and plan.step("close").gripper.force > 0
    assert plan.step("release").gripper.action == "open"


def test_trajectories_chain_and_end_at_the_grasp_and_home(planner):
    T_grasp = top_down_grasp([-0.08, -0.52, 0.03], -1.2)
    plan = planner.plan(planner.home, T_grasp, opening=0.06)
    chain = trajectories(plan)
    assert np.allclose(chain[0][1].positions[0], planner.home)
    for (_, a), (_, b) in zip(chain[:-1], chain[1:]):
        assert np.allclose(a.positions[-1], b.positions[0], atol=1e-9)
    for _, traj in chain:
        assert traj.joint_names == planner.joint_names
        assert traj.times[0] == 0.0 and np.all(np.diff(traj.times) > 0)
        assert np.allclose(traj.velocities[[0, -1]], 0.0)
    approach = plan.step("approach").trajectory
    assert np.allclose(approach.positions[-1], plan.q_grasp)
    assert any(np.allclose(plan.T_base_grasp, T) for T in (T_grasp, flipped_grasp(T_grasp)))
    assert np.allclose(planner.kinematics.fk(plan.q_grasp), tcp_from_grasp(plan.T_base_grasp), atol=1e-5)
    T_pre = planner.kinematics.fk(approach.positions[0])
    assert np.allclose(T_pre[:3, 3], T_grasp[:3, 3] + [0, 0, planner.config.pre_grasp_distance], atol=1e-5)
    assert np.allclose(chain[-1][1].positions[-1] % (2 * np.pi), planner.home % (2 * np.pi), atol=1e-9)


def test_every_sample_of_planned_trajectories_is_within_limits_and_clears_the_table(planner):
    kin = planner.kinematics
    for T_grasp in random_grasps(15, seed=11):
        plan = planner.plan(planner.home, T_grasp, opening=0.08)
        for name, traj in trajectories(plan):
            q, v = traj.positions, traj.velocities
            assert np.all(q >= kin.limits.lower - 1e-9) and np.all(q <= kin.limits.upper + 1e-9), name
            assert np.all(np.abs(v) <= planner.limits.velocity * (1 + 1e-6)), name
            assert np.all(np.abs(np.diff(q, axis=0)) <= planner.limits.velocity * 1.001 * np.diff(traj.times)[:, None]), name
            z = kin.frame_positions(q, ("fingertip_1", "fingertip_2", "tcp"))[:, :, 2]
            assert z.min() >= planner.config.clearance_margin - 1e-9, name


def test_straight_line_segments_keep_the_tool_on_the_line_at_constant_orientation(planner):
    kin = planner.kinematics
    plan = planner.plan(planner.home, top_down_grasp([0.1, -0.35, 0.02], 2.0), opening=0.08)
    for name in ("approach", "lift", "retreat"):
        q = plan.step(name).trajectory.positions
        P = kin.frame_positions(q, ("tcp",))[:, 0]
        a, b = P[0], P[-1]
        d = (b - a) / np.linalg.norm(b - a)
        off_line = np.linalg.norm((P - a) - ((P - a) @ d)[:, None] * d, axis=1)
        assert off_line.max() < 1e-3, name
        assert abs(abs(d[2]) - 1.0) < 1e-6  # vertical
        R0 = kin.fk(q[0])[:3, :3]
        for qi in q[:: max(1, len(q) // 10)]:
            assert np.allclose(kin.fk(qi)[:3, :3], R0, atol=2e-3), name


def test_lift_goes_straight_up_by_the_lift_height(planner):
    plan = planner.plan(planner.home, top_down_grasp([0.0, -0.45, 0.025], 0.0), opening=0.08)
    lift = plan.step("lift").trajectory
    start, end = (planner.kinematics.fk(q)[:3, 3] for q in lift.positions[[0, -1]])
    assert np.allclose(end - start, [0, 0, planner.config.lift_height], atol=1e-5)


def test_place_defaults_to_the_drop_zone_and_can_be_given(planner):
    T_grasp = top_down_grasp([0.0, -0.45, 0.025], 0.5)
    plan = planner.plan(planner.home, T_grasp, opening=0.08)
    assert np.allclose(planner.kinematics.fk(plan.q_place)[:3, 3], planner.config.place, atol=1e-5)
    assert np.allclose(planner.config.place, load_description().config["workcell"]["drop_zone"])
    custom = np.array([-0.30, -0.35, 0.12])
    plan = planner.plan(planner.home, T_grasp, opening=0.08, place=custom)
    assert np.allclose(planner.kinematics.fk(plan.q_place)[:3, 3], custom, atol=1e-5)


def test_pose_two_metres_away_fails_as_unreachable(planner):
    with pytest.raises(PlanningError) as err:
        planner.plan(planner.home, top_down_grasp([2.0, -0.45, 0.03], 0.0), opening=0.08)
    assert err.value.reason == "unreachable"


def test_grasp_below_the_table_fails_with_table_clearance(planner):
    with pytest.raises(PlanningError) as err:
        planner.plan(planner.home, top_down_grasp([0.0, -0.45, -0.02], 0.0), opening=0.08)
    assert err.value.reason == "table_clearance"
    with pytest.raises(PlanningError) as err:
        planner.plan(planner.home, top_down_grasp([0.0, -0.45, 0.03], 0.0), opening=0.08, place=[0.35, -0.3, 0.0])
    assert err.value.reason == "table_clearance"


def test_bad_inputs_fail_with_bad_input(planner):
    T = top_down_grasp([0.0, -0.45, 0.03], 0.0)
    for kwargs in ({"opening": 0.0}, {"opening": 0.5}):
        with pytest.raises(PlanningError) as err:
            planner.plan(planner.home, T, **kwargs)
        assert err.value.reason == "bad_input"
    with pytest.raises(PlanningError) as err:
        planner.plan(planner.home[:5], T, opening=0.08)
    assert err.value.reason == "bad_input"
    skewed = T.copy()
    skewed[:3, :3] *= 2.0
    with pytest.raises(PlanningError) as err:
        planner.plan(planner.home, skewed, opening=0.08)
    assert err.value.reason == "bad_input"


def _trajectory(planner, positions, dt=0.1):
    positions = np.asarray(positions, dtype=float)
    times = np.arange(len(positions)) * dt
    return JointTrajectory(planner.joint_names, times, positions, np.zeros_like(positions))


def test_checks_refuse_limit_velocity_and_table_violations_instead_of_clipping(planner):
    q = planner.home.copy()
    beyond = q.copy()
    beyond[2] = planner.kinematics.limits.lower[2] - 0.01
    with pytest.raises(PlanningError) as err:
        planner.check_trajectory(_trajectory(planner, [q, beyond]), "test")
    assert err.value.reason == "joint_limits"
    jump = q.copy()
    jump[0] += 0.2  # 2 rad/s over 0.1 s
    with pytest.raises(PlanningError) as err:
        planner.check_trajectory(_trajectory(planner, [q, jump]), "test")
    assert err.value.reason == "velocity_limits"
    low = planner.kinematics.ik_grasp(top_down_grasp([0.0, -0.45, 0.0], 0.0), q)[0].q  # TCP on the table top
    with pytest.raises(PlanningError) as err:
        planner.check_trajectory(_trajectory(planner, [low]), "test")
    assert err.value.reason == "table_clearance"
    assert len(CHECK_FRAMES) >= 6


def test_move_to_and_retreat(planner):
    plan = planner.plan(planner.home, top_down_grasp([0.05, -0.40, 0.02], 1.0), opening=0.08)
    q_grasp = plan.q_grasp
    up = planner.retreat(q_grasp, distance=0.10)
    start, end = (planner.kinematics.fk(q) for q in up.positions[[0, -1]])
    assert np.allclose(end[:3, 3] - start[:3, 3], [0, 0, 0.10], atol=1e-5)
    assert np.allclose(end[:3, :3], start[:3, :3], atol=1e-5)
    home = planner.move_to(up.positions[-1], planner.home)
    assert np.allclose(home.positions[-1], planner.home, atol=1e-9)
    wound = planner.home.copy()
    wound[5] += 2 * np.pi - 0.1  # the same wrist angle less 0.1 rad, one turn round
    short = planner.move_to(planner.home, wound)
    assert np.abs(short.positions[-1][5] - planner.home[5]) == pytest.approx(0.1, abs=1e-9)


def test_recovery_from_a_pose_inside_the_clearance_may_only_go_up(planner):
    low = planner.kinematics.ik_grasp(top_down_grasp([0.0, -0.45, 0.005], 0.0), planner.home)[0].q
    up = planner.retreat(low, distance=0.10)
    assert planner.kinematics.fk(up.positions[-1])[2, 3] == pytest.approx(0.105, abs=1e-5)


def test_observe_pose_is_within_limits_and_out_of_the_camera_view(planner):
    assert planner.kinematics.within_limits(planner.observe)
    assert planner.in_camera_view(planner.observe) == ()
    plan = planner.plan(planner.home, top_down_grasp([0.0, -0.45, 0.03], 0.0), opening=0.08)
    over_the_workspace = planner.in_camera_view(plan.q_grasp)
    assert "tcp" in over_the_workspace and "j2s6s200_link_6" in over_the_workspace
    planner.move_to(planner.home, planner.observe)  # reachable with a checked trajectory


def test_plan_from_the_observe_pose(planner):
    plan = planner.plan(planner.observe, top_down_grasp([-0.1, -0.55, 0.02], 0.7), opening=0.1)
    assert np.allclose(plan.steps[1].trajectory.positions[0], planner.observe)

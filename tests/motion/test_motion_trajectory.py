"""Ruckig time parametrisation: vectorised sampling equals Ruckig's own, limits hold, paths are followed."""
import numpy as np

from motion.trajectory import (
    MotionLimits,
    PathLimits,
    evaluate_segment,
    joint_space_trajectory,
    path_trajectory,
    ruckig_segment,
    sample_times,
)

LIMITS = MotionLimits(
    velocity=np.array([0.628] * 3 + [0.838] * 3),
    acceleration=np.array([1.0] * 3 + [1.5] * 3),
    jerk=np.array([5.0] * 3 + [8.0] * 3),
)
NAMES = tuple(f"j{i}" for i in range(6))


def test_vectorised_sampling_equals_ruckig_at_time_for_state_to_state_segments():
    rng = np.random.default_rng(0)
    for i in range(40):
        a, b = rng.uniform(-2, 2, 6), rng.uniform(-2, 2, 6)
        v0 = rng.uniform(-0.8, 0.8, 6) * LIMITS.velocity if i % 2 else None
        v1 = rng.uniform(-0.5, 0.5, 6) * LIMITS.velocity if i % 3 == 0 else None
        traj = ruckig_segment(a, b, LIMITS.velocity, LIMITS.acceleration, LIMITS.jerk, v0, v1)
        times = np.linspace(0.0, traj.duration, 53)
        positions, velocities = evaluate_segment(traj, times)
        expected = [traj.at_time(t) for t in times]
        assert np.allclose(positions, [e[0] for e in expected], atol=1e-12)
        assert np.allclose(velocities, [e[1] for e in expected], atol=1e-12)


def test_sample_times_start_at_zero_end_exactly_and_increase():
    for duration in (0.0, 0.013, 1.0, 2.4199, 2.4301):
        times = sample_times(duration, 0.02)
        assert times[0] == 0.0 and times[-1] == duration
        assert np.all(np.diff(times) > 0) if len(times) > 1 else duration == 0.0
        assert np.all(np.diff(times) <= 0.03 + 1e-12)


def test_joint_space_trajectory_reaches_waypoints_at_rest_within_velocity_limits():
    waypoints = np.array([[0, 2.9, 1.3, 4.2, 1.4, 0], [1.0, 2.5, 1.0, 4.0, 1.0, 1.0], [0.5, 2.0, 1.5, 3.5, 2.0, -1.0]])
    traj = joint_space_trajectory(waypoints, LIMITS, 0.02, NAMES)
    assert np.allclose(traj.positions[0], waypoints[0]) and np.allclose(traj.positions[-1], waypoints[-1])
    assert np.min(np.linalg.norm(traj.positions - waypoints[1], axis=1)) < 1e-9  # passes the middle waypoint
    assert np.all(np.abs(traj.velocities) <= LIMITS.velocity * (1 + 1e-9))
    assert np.all(np.diff(traj.times) > 0)


def test_path_trajectory_follows_the_knots_and_respects_joint_and_path_limits():
    s = np.linspace(0.0, 0.1, 6)
    knots = np.outer(s, [1.0, -2.0, 0.5, 8.0, 0.0, 0.1]) + np.array([0, 2.9, 1.3, 4.2, 1.4, 0])
    path = PathLimits(speed=0.1, acceleration=0.5, jerk=5.0)
    traj = path_trajectory(knots, s, path, LIMITS, 0.02, NAMES)
    assert np.allclose(traj.positions[0], knots[0]) and np.allclose(traj.positions[-1], knots[-1])
    # Every sample lies on the knot polyline (here a straight line in joint space).
    direction = (knots[-1] - knots[0]) / np.linalg.norm(knots[-1] - knots[0])
    rel = traj.positions - knots[0]
    assert np.allclose(rel - (rel @ direction)[:, None] * direction, 0.0, atol=1e-12)
    assert np.all(np.abs(traj.velocities) <= LIMITS.velocity * (1 + 1e-9))
    # joint 4 moves 8 rad per metre: its 0.838 rad/s limit, not the 0.1 m/s path speed, sets the pace.
    assert np.abs(traj.velocities[:, 3]).max() > 0.8 * LIMITS.velocity[3]

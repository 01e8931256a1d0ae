"""Time parametrisation with Ruckig (community edition) and sampling into ``JointTrajectory``.

The community edition has no intermediate waypoints, so multi-point motions
are chained state-to-state segments: each segment starts in the state the
previous one ended in. Two kinds of motion:

- joint-space moves (:func:`joint_space_trajectory`): one 6-DoF Ruckig
  segment per pair of waypoints, with the joint velocity, acceleration and
  jerk limits;
- straight-line Cartesian moves (:func:`path_trajectory`): the joint path is
  given as dense IK knots over the arc length s; a 1-DoF Ruckig profile times
  s, with speed, acceleration and jerk bounded so that no joint exceeds its
  limits, and the joints follow the knots exactly.

Samples are evaluated from Ruckig's piecewise-cubic profiles with numpy over
all sample times at once (the same polynomials ``Trajectory.at_time`` uses).
Ruckig does not enforce position limits: the planner checks every sample.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import ruckig

from hardware.types import JointTrajectory
from motion.errors import PlanningError, PlanningReason


@dataclass(frozen=True)
class MotionLimits:
    """Per-joint velocity (rad/s), acceleration (rad/s^2) and jerk (rad/s^3) limits."""

    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray


@dataclass(frozen=True)
class PathLimits:
    """Limits on the arc length of a straight-line move: speed (m/s), acceleration (m/s^2), jerk (m/s^3)."""

    speed: float
    acceleration: float
    jerk: float


_RESULTS_OK = (ruckig.Result.Working, ruckig.Result.Finished)


def ruckig_segment(
    q_start: np.ndarray,
    q_goal: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    jerk: np.ndarray,
    v_start: np.ndarray | None = None,
    v_goal: np.ndarray | None = None,
) -> ruckig.Trajectory:
    """One time-optimal, synchronised state-to-state segment (accelerations zero at both ends)."""
    dofs = len(q_start)
    inp = ruckig.InputParameter(dofs)
    inp.current_position = np.asarray(q_start, dtype=float).tolist()
    inp.target_position = np.asarray(q_goal, dtype=float).tolist()
    if v_start is not None:
        inp.current_velocity = np.asarray(v_start, dtype=float).tolist()
    if v_goal is not None:
        inp.target_velocity = np.asarray(v_goal, dtype=float).tolist()
    inp.max_velocity = np.asarray(velocity, dtype=float).tolist()
    inp.max_acceleration = np.asarray(acceleration, dtype=float).tolist()
    inp.max_jerk = np.asarray(jerk, dtype=float).tolist()
    traj = ruckig.Trajectory(dofs)
    result = ruckig.Ruckig(dofs).calculate(inp, traj)
    if result not in _RESULTS_OK:
        raise PlanningError(PlanningReason.TRAJECTORY_FAILED, f"Ruckig could not plan from {np.round(q_start, 4).tolist()} to {np.round(q_goal, 4).tolist()}: {result}")
    return traj


def evaluate_segment(traj: ruckig.Trajectory, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Positions and velocities (len(times), dofs) of a Ruckig trajectory, vectorised over times and joints.

    Each joint's profile is seven constant-jerk phases; past its end a joint
    keeps its final velocity, as in Ruckig.
    """
    times = np.asarray(times, dtype=float)
    profiles = traj.profiles
    if len(profiles) != 1 or any(p.brake.duration > 0.0 or p.accel.duration > 0.0 for p in profiles[0]):
        # A start beyond the limits (brake) or a post-profile: not what the planner makes; use Ruckig's own sampler.
        samples = [traj.at_time(t) for t in times]
        return np.array([x[0] for x in samples]), np.array([x[1] for x in samples])
    profiles = profiles[0]
    durations = np.array([p.t for p in profiles])  # (dofs, 7)
    jerk = np.array([p.j for p in profiles])
    acc = np.array([p.a for p in profiles])  # (dofs, 8): phase start states and the final state
    vel = np.array([p.v for p in profiles])
    pos = np.array([p.p for p in profiles])
    starts = np.concatenate([np.zeros((len(profiles), 1)), np.cumsum(durations, axis=1)], axis=1)
    dofs = np.arange(len(profiles))
    phase = np.clip((times[:, None, None] >= starts[None, :, 1:]).sum(axis=2), 0, 6)  # (T, dofs)
    end = starts[:, -1]
    beyond = times[:, None] > end[None, :]
    dt = np.where(beyond, 0.0, times[:, None] - starts[dofs, phase])
    j, a, v, p = jerk[dofs, phase], acc[dofs, phase], vel[dofs, phase], pos[dofs, phase]
    positions = p + dt * (v + dt * (a / 2.0 + dt * j / 6.0))
    velocities = v + dt * (a + dt * j / 2.0)
    extra = times[:, None] - end[None, :]
    positions = np.where(beyond, pos[:, -1] + vel[:, -1] * extra, positions)
    velocities = np.where(beyond, vel[:, -1], velocities)
    return positions, velocities


def sample_times(duration: float, period: float) -> np.ndarray:
    """0, period, 2 period, ... and the exact end; a last interval shorter than half a period is merged."""
    if duration <= 0.0:
        return np.array([0.0])
    times = np.arange(0.0, duration, period)
    if duration - times[-1] < 0.5 * period and len(times) > 1:
        times = times[:-1]
    return np.append(times, duration)


def joint_space_trajectory(
    waypoints: np.ndarray,
    limits: MotionLimits,
    period: float,
    joint_names: tuple[str, ...],
) -> JointTrajectory:
    """Rest-to-rest Ruckig segments chained through ``waypoints`` (K, dofs), sampled every ``period`` s."""
    waypoints = np.atleast_2d(np.asarray(waypoints, dtype=float))
    times_all, pos_all, vel_all = [np.zeros(1)], [waypoints[:1]], [np.zeros((1, waypoints.shape[1]))]
    t0 = 0.0
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        if float(np.max(np.abs(b - a))) <= 1e-12:
            continue
        traj = ruckig_segment(a, b, limits.velocity, limits.acceleration, limits.jerk)
        times = sample_times(traj.duration, period)[1:]
        pos, vel = evaluate_segment(traj, times)
        pos[-1] = b  # the exact goal, not its floating-point evaluation
        vel[-1] = 0.0
        times_all.append(times + t0)
        pos_all.append(pos)
        vel_all.append(vel)
        t0 += traj.duration
    return JointTrajectory(joint_names, np.concatenate(times_all), np.vstack(pos_all), np.vstack(vel_all))


def path_trajectory(
    knots: np.ndarray,
    arc_length: np.ndarray,
    path_limits: PathLimits,
    limits: MotionLimits,
    period: float,
    joint_names: tuple[str, ...],
) -> JointTrajectory:
    """Time a joint path given as knots (K, dofs) at arc lengths s (K,) with a 1-DoF Ruckig profile on s.

    Between knots the joints move linearly in s, so dq/ds is constant per
    interval; the s limits are scaled down so that |dq/ds| * ds/dt stays
    inside every joint's velocity limit (and likewise for acceleration and
    jerk, to first order).
    """
    knots = np.asarray(knots, dtype=float)
    s = np.asarray(arc_length, dtype=float)
    length = float(s[-1] - s[0])
    if length <= 0.0:
        return JointTrajectory(joint_names, np.zeros(1), knots[:1].copy(), np.zeros((1, knots.shape[1])))
    slope = np.abs(np.diff(knots, axis=0) / np.diff(s)[:, None]).max(axis=0)  # max |dq/ds| per joint
    slope = np.maximum(slope, 1e-9)
    speed = min(path_limits.speed, float(np.min(limits.velocity / slope)))
    acceleration = min(path_limits.acceleration, float(np.min(limits.acceleration / slope)))
    jerk = min(path_limits.jerk, float(np.min(limits.jerk / slope)))
    traj = ruckig_segment([0.0], [length], [speed], [acceleration], [jerk])
    times = sample_times(traj.duration, period)
    s_t, sdot_t = evaluate_segment(traj, times)
    s_t = np.clip(s_t[:, 0], 0.0, length) + s[0]
    interval = np.clip(np.searchsorted(s, s_t, side="right") - 1, 0, len(s) - 2)
    frac = (s_t - s[interval]) / (s[interval + 1] - s[interval])
    positions = knots[interval] + frac[:, None] * (knots[interval + 1] - knots[interval])
    dq_ds = (knots[interval + 1] - knots[interval]) / (s[interval + 1] - s[interval])[:, None]
    velocities = dq_ds * sdot_t
    positions[0], positions[-1] = knots[0], knots[-1]
    velocities[0], velocities[-1] = 0.0, 0.0
    return JointTrajectory(joint_names, times, positions, velocities)

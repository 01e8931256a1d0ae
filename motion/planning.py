"""Grasp pose to pick-and-place motion: IK targets, straight-line and joint-space moves, checks.

A plan from a grasp pose (``T_base_grasp``: z = approach, x = closing, origin
= TCP) is a list of steps, each either one trajectory or one gripper command:

    pick:  open (to the grasp opening), pre_grasp (joint space, to
           ``pre_grasp_distance`` above the grasp along the approach axis),
           approach (straight line), close
    lift:  lift (straight up)
    place: transfer (joint space, to the place pose), release (open),
           retreat (straight up), home (joint space)

Straight lines are dense IK knots (``line_step`` apart, each seeded by the
previous one) timed by one Ruckig profile on the arc length; joint-space moves
are Ruckig segments. Every trajectory is checked before it is returned: joint
positions inside the limits and velocities inside the velocity limits at every
sample, and the fingertips, TCP, end-effector origin and wrist/elbow joints
above the table (z = 0) by the clearance margin (joint origins by the margin
plus a link radius) at every sample, with Pinocchio's kinematic chain. A
violation raises :class:`PlanningError`; nothing is clipped.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hardware.robot_description import load_description
from hardware.types import JointTrajectory
from motion.errors import PlanningError, PlanningReason
from motion.kinematics import ArmKinematics
from motion.trajectory import MotionLimits, PathLimits, joint_space_trajectory, path_trajectory

PHASES = ("pick", "lift", "carry", "place")  # the executive checks the hold after the lift and after the carry

# Points that must clear the table. The first group by the clearance margin,
# the joint origins (inside the wrist and elbow bodies) by the margin plus the link radius.
TIP_FRAMES = ("fingertip_1", "fingertip_2", "tcp", "j2s6s200_end_effector")
BODY_FRAMES = ("j2s6s200_link_6", "j2s6s200_link_5", "j2s6s200_link_4", "j2s6s200_link_3")
CHECK_FRAMES = TIP_FRAMES + BODY_FRAMES

# The chain drawn through the arm for the camera-view check (link origins, then each finger).
VIEW_CHAINS = (
    ("base", "j2s6s200_link_1", "j2s6s200_link_2", "j2s6s200_link_3", "j2s6s200_link_4",
     "j2s6s200_link_5", "j2s6s200_link_6", "j2s6s200_end_effector", "tcp"),
    ("j2s6s200_link_6", "j2s6s200_link_finger_1", "j2s6s200_link_finger_tip_1", "fingertip_1"),
    ("j2s6s200_link_6", "j2s6s200_link_finger_2", "j2s6s200_link_finger_tip_2", "fingertip_2"),
)


@dataclass(frozen=True)
class GripperCommand:
    """``action`` "open" (to ``width`` m, fully when None) or "close" (with ``force`` N, adapter default when None)."""

    action: str
    width: float | None = None
    force: float | None = None


@dataclass(frozen=True)
class PlanStep:
    """One step of a plan: exactly one of ``trajectory`` and ``gripper`` is set."""

    name: str
    phase: str
    trajectory: JointTrajectory | None = None
    gripper: GripperCommand | None = None


@dataclass(frozen=True)
class PickPlacePlan:
    """Steps in execution order plus the poses the planner chose.

    ``T_base_grasp`` is the grasp actually planned: the requested one or its
    yaw + pi twin (same finger contacts), whichever the wrist reaches with
    less turning.
    """

    steps: tuple[PlanStep, ...]
    T_base_grasp: np.ndarray
    q_grasp: np.ndarray
    T_base_place: np.ndarray
    q_place: np.ndarray

    @property
    def duration(self) -> float:
        """Total arm motion time, s (gripper steps not included)."""
        return float(sum(s.trajectory.duration for s in self.steps if s.trajectory is not None))

    def step(self, name: str) -> PlanStep:
        for s in self.steps:
            if s.name == name:
                return s
        raise KeyError(name)

    def phase(self, phase: str) -> tuple[PlanStep, ...]:
        return tuple(s for s in self.steps if s.phase == phase)


@dataclass(frozen=True)
class MotionConfig:
    """The ``[motion]`` section of jaco2.toml, plus the limits and places it relies on."""

    observe: np.ndarray
    pre_grasp_distance: float
    lift_height: float
    retreat_distance: float
    place: np.ndarray
    clearance_margin: float
    link_radius: float
    sample_period: float
    line_step: float
    line_speed: float
    line_acceleration: float
    line_jerk: float
    line_max_joint_step: float
    max_velocity: np.ndarray
    max_acceleration: np.ndarray
    max_jerk: np.ndarray
    grip_force: float
    max_opening: float
    camera: dict = field(default_factory=dict)

    @classmethod
    def from_config(cls, cfg: dict) -> MotionConfig:
        """Build from the parsed jaco2.toml; a missing or bad key raises PlanningError(PlanningReason.BAD_CONFIG)."""
        try:
            m, robot = cfg["motion"], cfg["robot"]
            place = m.get("place") or cfg["workcell"]["drop_zone"]
            out = cls(
                observe=np.array(m["observe"], dtype=float),
                pre_grasp_distance=float(m["pre_grasp_distance"]),
                lift_height=float(m["lift_height"]),
                retreat_distance=float(m["retreat_distance"]),
                place=np.array(place, dtype=float),
                clearance_margin=float(m["clearance_margin"]),
                link_radius=float(m["link_radius"]),
                sample_period=float(m["sample_period"]),
                line_step=float(m["line_step"]),
                line_speed=float(m["line_speed"]),
                line_acceleration=float(m["line_acceleration"]),
                line_jerk=float(m["line_jerk"]),
                line_max_joint_step=float(m["line_max_joint_step"]),
                max_velocity=np.array(robot["max_velocity"], dtype=float),
                max_acceleration=np.array(robot["max_acceleration"], dtype=float),
                max_jerk=np.array(robot["max_jerk"], dtype=float),
                grip_force=float(m.get("grip_force", cfg["gripper"]["default_force"])),
                max_opening=float(cfg["gripper"]["max_opening"]),
                camera=dict(cfg.get("camera", {})),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise PlanningError(PlanningReason.BAD_CONFIG, f"jaco2.toml [motion]/[robot]: missing or malformed entry ({exc!r}); see hardware/jaco2.toml") from exc
        if out.observe.shape != (6,) or out.place.shape != (3,):
            raise PlanningError(PlanningReason.BAD_CONFIG, "jaco2.toml [motion]: observe needs 6 joint angles and place 3 coordinates (or empty)")
        positive = ("pre_grasp_distance", "lift_height", "retreat_distance", "sample_period", "line_step",
                    "line_speed", "line_acceleration", "line_jerk", "line_max_joint_step")
        for name in positive:
            if not getattr(out, name) > 0.0:
                raise PlanningError(PlanningReason.BAD_CONFIG, f"jaco2.toml [motion] {name} = {getattr(out, name)} must be positive")
        return out


def camera_view_intrusions(kinematics: ArmKinematics, camera: dict, q: np.ndarray, radius: float) -> tuple[str, ...]:
    """Frames of the arm (spheres of ``radius`` along its links) that the top-down camera would see over the table.

    The camera (jaco2.toml [camera]: position, look_at, up, width, height,
    vertical_fov_deg, near) is a pinhole with square pixels; a point counts
    when it lies between the near plane and the table and its sphere reaches
    into the image.
    """
    position = np.asarray(camera["position"], dtype=float)
    forward = np.asarray(camera["look_at"], dtype=float) - position
    forward /= np.linalg.norm(forward)
    up = np.asarray(camera["up"], dtype=float)
    down = -(up - np.dot(up, forward) * forward)
    down /= np.linalg.norm(down)
    right = np.cross(down, forward)
    R_base_camera = np.stack([right, down, forward], axis=1)  # OpenCV optical frame
    width, height = float(camera["width"]), float(camera["height"])
    focal = 0.5 * height / np.tan(np.radians(float(camera["vertical_fov_deg"])) / 2.0)
    names, points = [], []
    for chain in VIEW_CHAINS:
        P = kinematics.frame_positions(np.asarray(q, dtype=float)[None], chain)[0]
        for k in range(len(chain) - 1):
            for t in np.linspace(0.0, 1.0, 5, endpoint=False):
                names.append(chain[k])
                points.append(P[k] + t * (P[k + 1] - P[k]))
        names.append(chain[-1])
        points.append(P[-1])
    points = np.array(points)
    C = (points - position) @ R_base_camera
    depth = C[:, 2]
    in_range = (depth > float(camera.get("near", 0.0))) & (points[:, 2] >= 0.0)
    depth = np.where(in_range, depth, 1.0)
    u = focal * C[:, 0] / depth + width / 2.0
    v = focal * C[:, 1] / depth + height / 2.0
    reach = focal * radius / depth
    outside = np.hypot(np.maximum(np.maximum(-u, u - width), 0.0), np.maximum(np.maximum(-v, v - height), 0.0))
    seen = in_range & (outside < reach)
    return tuple(dict.fromkeys(n for n, s in zip(names, seen) if s))


class PickAndPlacePlanner:
    """Plans pick, lift and place for a grasp pose, plus joint-space and retreat moves for recoveries."""

    def __init__(self, kinematics: ArmKinematics | None = None, config: MotionConfig | dict | None = None):
        self.kinematics = kinematics or ArmKinematics()
        if config is None:
            config = load_description().config
        self.config = config if isinstance(config, MotionConfig) else MotionConfig.from_config(config)
        kin = self.kinematics
        self.joint_names = kin.joint_names
        self.limits = MotionLimits(self.config.max_velocity, self.config.max_acceleration, self.config.max_jerk)
        self.path_limits = PathLimits(self.config.line_speed, self.config.line_acceleration, self.config.line_jerk)
        margin = self.config.clearance_margin
        self._floor = np.array([margin] * len(TIP_FRAMES) + [margin + self.config.link_radius] * len(BODY_FRAMES))
        self.home = kin.home.copy()
        self.observe = self.config.observe.copy()
        if not kin.within_limits(self.observe):
            raise PlanningError(PlanningReason.BAD_CONFIG, f"jaco2.toml [motion] observe {self.observe.tolist()} is outside the joint limits")
        if self.config.camera:
            seen = camera_view_intrusions(kin, self.config.camera, self.observe, self.config.link_radius)
            if seen:
                raise PlanningError(PlanningReason.BAD_CONFIG, f"jaco2.toml [motion] observe pose puts {', '.join(seen)} in the camera's view: choose another pose")

    # ------------------------------------------------------------------ inputs
    def _joints(self, q: np.ndarray, what: str) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            raise PlanningError(PlanningReason.BAD_INPUT, f"{what}: expected 6 finite joint angles (rad) in arm_joints order, got {np.shape(q)}")
        if not self.kinematics.within_limits(q, tolerance=1e-6):
            raise PlanningError(PlanningReason.JOINT_LIMITS, f"{what} {np.round(q, 4).tolist()} is outside the joint limits")
        return q

    @staticmethod
    def _pose(T: np.ndarray, what: str) -> np.ndarray:
        T = np.asarray(T, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise PlanningError(PlanningReason.BAD_INPUT, f"{what}: expected a finite 4x4 pose, got shape {T.shape}")
        R = T[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0.0:
            raise PlanningError(PlanningReason.BAD_INPUT, f"{what}: the rotation part is not a proper rotation matrix")
        return T

    def _check_tcp_height(self, T_base_grasp: np.ndarray, what: str) -> None:
        z = float(T_base_grasp[2, 3])
        if z < self.config.clearance_margin:
            raise PlanningError(
                PlanningReason.TABLE_CLEARANCE,
                f"{what} puts the TCP (where the fingertips close) at z = {z:.3f} m, below the table top + "
                f"{self.config.clearance_margin:.3f} m clearance: raise the grasp",
            )

    # ------------------------------------------------------------------ checks
    def check_trajectory(self, trajectory: JointTrajectory, what: str, floor: np.ndarray | None = None) -> None:
        """Raise PlanningError unless every sample is inside the position and velocity limits and clears the table.

        ``floor`` (m, one per CHECK_FRAMES point) overrides the clearance heights.
        """
        self.check_trajectories([(what, trajectory, floor)])

    def check_trajectories(self, items: list[tuple[str, JointTrajectory, np.ndarray | None]]) -> None:
        """:meth:`check_trajectory` for several (name, trajectory, floor) at once: one batched FK over all samples."""
        limits = self.kinematics.limits
        vmax = self.limits.velocity * (1.0 + 1e-6)
        for what, trajectory, _ in items:
            q, t = trajectory.positions, trajectory.times
            outside = (q < limits.lower - 1e-9) | (q > limits.upper + 1e-9)
            if outside.any():
                i, j = np.argwhere(outside)[0]
                raise PlanningError(PlanningReason.JOINT_LIMITS, f"{what}: {self.joint_names[j]} reaches {q[i, j]:.4f} rad at t = {t[i]:.2f} s, outside [{limits.lower[j]:.4f}, {limits.upper[j]:.4f}]")
            v = trajectory.velocities
            fast = np.abs(v) > vmax if v is not None else np.zeros_like(q, dtype=bool)
            # The arm interpolates linearly between samples: the chords must respect the limits too.
            chords = np.abs(np.diff(q, axis=0)) > vmax * (1.0 + 1e-3) * np.diff(t)[:, None]
            if fast.any() or chords.any():
                i, j = np.argwhere(fast)[0] if fast.any() else np.argwhere(chords)[0]
                raise PlanningError(PlanningReason.VELOCITY_LIMITS, f"{what}: {self.joint_names[j]} exceeds {self.limits.velocity[j]:.3f} rad/s at t = {t[i]:.2f} s")
        heights = self.kinematics.frame_positions(np.vstack([traj.positions for _, traj, _ in items]), CHECK_FRAMES)[:, :, 2]
        start = 0
        for what, trajectory, floor in items:
            h = heights[start : start + len(trajectory.times)]
            start += len(trajectory.times)
            required = self._floor if floor is None else floor
            low = h < required - 1e-9
            if low.any():
                i, k = np.argwhere(low)[0]
                raise PlanningError(PlanningReason.TABLE_CLEARANCE, f"{what}: {CHECK_FRAMES[k]} comes to z = {h[i, k]:.3f} m at t = {trajectory.times[i]:.2f} s, closer to the table than {required[k]:.3f} m")

    def _recovery_floor(self, q_start: np.ndarray) -> np.ndarray:
        """A recovery starting closer to the table than the margin may not go any lower than it started."""
        start = self.kinematics.frame_positions(q_start[None], CHECK_FRAMES)[0, :, 2]
        return np.minimum(self._floor, start)

    # ------------------------------------------------------------------ building blocks
    def _line_knots(self, q_from: np.ndarray, direction: np.ndarray, distance: float, what: str) -> tuple[np.ndarray, np.ndarray]:
        """Dense IK knots moving the TCP by ``distance`` along the unit ``direction`` at constant orientation."""
        kin = self.kinematics
        n = max(1, int(np.ceil(distance / self.config.line_step - 1e-9)))
        s = np.linspace(0.0, distance, n + 1)
        T0 = kin.fk(q_from)
        knots = np.empty((n + 1, 6))
        knots[0] = q_from
        target = T0.copy()
        for i in range(1, n + 1):
            target[:3, 3] = T0[:3, 3] + s[i] * direction
            # Extrapolating the last two knots puts the seed within second order of the solution: one Newton step.
            seed = knots[i - 1] if i == 1 else 2.0 * knots[i - 1] - knots[i - 2]
            result = kin.ik_near(target, seed)
            if not result.success:
                raise PlanningError(result.reason, f"{what}: no IK solution {s[i]:.3f} m along the straight line ({result.reason})")
            jump = float(np.max(np.abs(result.q - knots[i - 1])))
            if jump > self.config.line_max_joint_step:
                raise PlanningError(PlanningReason.PATH_DEVIATION, f"{what}: the joints jump {jump:.2f} rad between line knots {s[i]:.3f} m along (a singularity or branch change)")
            knots[i] = result.q
        return knots, s

    def _line(self, q_from: np.ndarray, direction: np.ndarray, distance: float, what: str) -> JointTrajectory:
        knots, s = self._line_knots(q_from, direction, distance, what)
        return path_trajectory(knots, s, self.path_limits, self.limits, self.config.sample_period, self.joint_names)

    def _joint_move(self, q_from: np.ndarray, q_to: np.ndarray) -> JointTrajectory:
        return joint_space_trajectory(np.stack([q_from, q_to]), self.limits, self.config.sample_period, self.joint_names)

    def _solve_grasp(self, T_base_grasp: np.ndarray, q_seed: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
        result, T = self.kinematics.ik_grasp(T_base_grasp, q_seed)
        if not result.success:
            p = np.round(T_base_grasp[:3, 3], 3).tolist()
            hint = {
                PlanningReason.UNREACHABLE: "it is beyond the arm's reach",
                PlanningReason.JOINT_LIMITS: "the arm reaches it only outside its joint limits",
            }.get(result.reason, "inverse kinematics did not converge from any seed")
            raise PlanningError(result.reason, f"{what} at {p} m: {hint}")
        return result.q, T

    # ------------------------------------------------------------------ public API
    def plan(self, q_start: np.ndarray, T_base_grasp: np.ndarray, opening: float, place: np.ndarray | None = None) -> PickPlacePlan:
        """The whole pick, lift and place from ``q_start`` for a grasp pose and jaw opening (m).

        ``place``: None = the configured place (jaco2.toml [motion] place, else
        [workcell] drop_zone), a 3-vector = the TCP position at release with
        the grasp's orientation, or a 4x4 pose in the grasp convention.
        """
        cfg = self.config
        q_start = self._joints(q_start, "plan: q_start")
        T_grasp = self._pose(T_base_grasp, "plan: T_base_grasp")
        if not np.isfinite(opening) or not 0.0 < opening <= cfg.max_opening + 1e-9:
            raise PlanningError(PlanningReason.BAD_INPUT, f"plan: opening {opening} m must be in (0, {cfg.max_opening}] (the gripper's maximum opening)")
        self._check_tcp_height(T_grasp, "grasp pose")
        if place is None:
            place = cfg.place
        place = np.asarray(place, dtype=float)
        if place.shape == (3,):
            T_place = T_grasp.copy()
            T_place[:3, 3] = place
        else:
            T_place = self._pose(place, "plan: place")
        self._check_tcp_height(T_place, "place pose")

        q_grasp, T_grasp = self._solve_grasp(T_grasp, q_start, "grasp pose")
        approach_axis = T_grasp[:3, 2]
        # Solve the approach upwards from the grasp so that it ends exactly at the grasp solution.
        knots, s = self._line_knots(q_grasp, -approach_axis, cfg.pre_grasp_distance, "approach")
        knots, s = knots[::-1].copy(), s[-1] - s[::-1]
        pre_grasp = self._joint_move(q_start, knots[0])
        approach = path_trajectory(knots, s, self.path_limits, self.limits, cfg.sample_period, self.joint_names)

        up = np.array([0.0, 0.0, 1.0])
        lift = self._line(q_grasp, up, cfg.lift_height, "lift")
        q_lifted = lift.positions[-1]
        q_place, T_place = self._solve_grasp(T_place, q_lifted, "place pose")
        transfer = self._joint_move(q_lifted, q_place)
        retreat = self._line(q_place, up, cfg.retreat_distance, "retreat")
        q_retreated = retreat.positions[-1]
        home = self._joint_move(q_retreated, self.kinematics.unwrap(self.home, q_retreated))
        named = (("pre_grasp", pre_grasp), ("approach", approach), ("lift", lift), ("transfer", transfer), ("retreat", retreat), ("home", home))
        self.check_trajectories([(name, traj, None) for name, traj in named])

        steps = (
            PlanStep("open", "pick", gripper=GripperCommand("open", width=float(opening))),
            PlanStep("pre_grasp", "pick", trajectory=pre_grasp),
            PlanStep("approach", "pick", trajectory=approach),
            PlanStep("close", "pick", gripper=GripperCommand("close", force=cfg.grip_force)),
            PlanStep("lift", "lift", trajectory=lift),
            PlanStep("transfer", "carry", trajectory=transfer),
            PlanStep("release", "place", gripper=GripperCommand("open")),
            PlanStep("retreat", "place", trajectory=retreat),
            PlanStep("home", "place", trajectory=home),
        )
        return PickPlacePlan(steps, T_grasp, q_grasp, T_place, q_place)

    def move_to(self, q_start: np.ndarray, q_goal: np.ndarray) -> JointTrajectory:
        """Joint-space move (continuous joints take the shorter way round inside their limits)."""
        q_start = self._joints(q_start, "move_to: q_start")
        q_goal = self.kinematics.unwrap(self._joints(q_goal, "move_to: q_goal"), q_start)
        traj = self._joint_move(q_start, q_goal)
        self.check_trajectory(traj, "move_to", floor=self._recovery_floor(q_start))
        return traj

    def retreat(self, q_start: np.ndarray, distance: float | None = 0.10) -> JointTrajectory:
        """Straight up by ``distance`` m (None = the configured retreat distance), orientation held."""
        q_start = self._joints(q_start, "retreat: q_start")
        distance = self.config.retreat_distance if distance is None else float(distance)
        if not np.isfinite(distance) or distance <= 0.0:
            raise PlanningError(PlanningReason.BAD_INPUT, f"retreat: distance {distance} m must be positive")
        traj = self._line(q_start, np.array([0.0, 0.0, 1.0]), distance, "retreat")
        self.check_trajectory(traj, "retreat", floor=self._recovery_floor(q_start))
        return traj

    def in_camera_view(self, q: np.ndarray) -> tuple[str, ...]:
        """Frames of the arm at ``q`` that the top-down camera would see (empty: out of view)."""
        return camera_view_intrusions(self.kinematics, self.config.camera, self._joints(q, "in_camera_view: q"), self.config.link_radius)

"""Forward and inverse kinematics of the Jaco2 j2s6s200 arm (Pinocchio).

One Pinocchio model, built from the same URDF text the simulation loads
(fingers fixed at their open angle), plus three frames added once: the tool
centre point ``tcp`` on the end-effector frame at ``T_end_effector_tcp``, and
``fingertip_1`` / ``fingertip_2`` at the far end of the distal finger links
(the points that could touch the table).

Public joint vectors are always the 6 arm angles (rad) in ``arm_joints``
order. Pinocchio stores the continuous joints 1, 4 and 6 as cos/sin pairs
(nq = 9, nv = 6); the conversion happens only here. Continuous-joint results
are unwrapped to the equivalent angle nearest the seed, kept inside the URDF's
+-2 pi so that trajectories never wind up.

Grasp convention (shared with perception's ``GraspPose``): ``T_base_grasp``
has z = approach direction, x = closing direction, origin = TCP. The URDF's
TCP frame has x = approach, y = closing; :func:`tcp_from_grasp` converts.
"""
from __future__ import annotations

import math
import threading
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import cv2
import numpy as np
import pinocchio as pin

from hardware.robot_description import RobotDescription, load_description
from hardware.types import JointLimits
from motion.errors import PlanningError, PlanningReason

# Far end of a distal finger link in its own frame: its extreme point along
# the approach axis with the fingers open (measured on the collision mesh).
FINGERTIP_IN_DISTAL_LINK = np.array([0.044, -0.003, 0.0])

# Columns of R_grasp_tcp: TCP x (approach) = grasp z, TCP y (closing) = grasp x, TCP z = grasp y.
_R_GRASP_TCP = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
_TWO_PI = 2.0 * np.pi


def tcp_from_grasp(T_base_grasp: np.ndarray) -> np.ndarray:
    """The URDF TCP frame pose (x = approach) for a grasp pose (z = approach, x = closing)."""
    T = np.array(T_base_grasp, dtype=float, copy=True)
    T[:3, :3] = T[:3, :3] @ _R_GRASP_TCP
    return T


def grasp_from_tcp(T_base_tcp: np.ndarray) -> np.ndarray:
    """Inverse of :func:`tcp_from_grasp`."""
    T = np.array(T_base_tcp, dtype=float, copy=True)
    T[:3, :3] = T[:3, :3] @ _R_GRASP_TCP.T
    return T


def top_down_grasp(position, yaw: float) -> np.ndarray:
    """A grasp pose with the approach straight down and the closing axis at ``yaw`` about base z."""
    c, s = np.cos(yaw), np.sin(yaw)
    T = np.eye(4)
    # x = closing (c, s, 0), z = approach (0, 0, -1), y = z cross x.
    T[:3, :3] = np.array([[c, s, 0.0], [s, -c, 0.0], [0.0, 0.0, -1.0]])
    T[:3, 3] = np.asarray(position, dtype=float)
    return T


def flipped_grasp(T_base_grasp: np.ndarray) -> np.ndarray:
    """The same grasp with the closing axis reversed (yaw + pi about the approach axis): the same finger contacts."""
    T = np.array(T_base_grasp, dtype=float, copy=True)
    T[:3, 0] *= -1.0
    T[:3, 1] *= -1.0
    return T


@dataclass(frozen=True)
class IKResult:
    """Outcome of inverse kinematics: q (6 angles, rad) is the solution when ``success``,
    else the best attempt; ``error`` is the norm of the SE(3) log error (m / rad)."""

    success: bool
    q: np.ndarray
    reason: PlanningReason | None  # None on success
    iterations: int
    error: float


@dataclass(frozen=True)
class IKSettings:
    """Damped least squares settings (reference: step 1, damping 1e-6, step norm cap 0.5 rad)."""

    tolerance: float = 1e-6
    damping: float = 1e-6
    max_step: float = 0.5
    max_iterations: int = 40
    restarts: int = 12
    restart_seed: int = 0


class ArmKinematics:
    """Kinematics of the arm: :meth:`fk`, :meth:`ik`, :meth:`ik_grasp`, batched :meth:`frame_positions`.

    Safe to share between threads: one lock guards the Pinocchio data buffer.
    """

    def __init__(self, description: RobotDescription | None = None, settings: IKSettings | None = None):
        self.description = description or load_description()
        self.settings = settings or IKSettings()
        urdf = self.description.urdf_text(movable_fingers=False)
        self.model = pin.buildModelFromXML(urdf)
        self.joint_names: tuple[str, ...] = self.description.arm_joints
        self._joint_ids = []
        self._continuous = np.zeros(6, dtype=bool)
        for i, name in enumerate(self.joint_names):
            if not self.model.existJointName(name):
                raise PlanningError(PlanningReason.BAD_INPUT, f"URDF {self.description.urdf_path}: arm joint {name} not found")
            jid = self.model.getJointId(name)
            joint = self.model.joints[jid]
            # The batched forward kinematics below relies on every arm joint turning about its local z.
            if joint.shortname() not in ("JointModelRZ", "JointModelRUBZ"):
                raise PlanningError(PlanningReason.BAD_INPUT, f"URDF {self.description.urdf_path}: joint {name} is {joint.shortname()}, expected a z revolute")
            self._joint_ids.append(jid)
            self._continuous[i] = joint.shortname() == "JointModelRUBZ"
        if self._joint_ids != list(range(1, 7)):
            raise PlanningError(PlanningReason.BAD_INPUT, f"URDF {self.description.urdf_path}: arm joints are not the model's serial chain 1..6")
        self._idx_q = np.array([self.model.joints[j].idx_q for j in self._joint_ids])
        recipe: list = [None] * self.model.nq
        for i, idx in enumerate(self._idx_q):
            if self._continuous[i]:
                recipe[idx], recipe[idx + 1] = (math.cos, i), (math.sin, i)
            else:
                recipe[idx] = (float, i)
        self._q_recipe = tuple(recipe)

        ee_id = self.model.getFrameId(self.description.end_effector_frame)
        ee = self.model.frames[ee_id]
        tcp_placement = ee.placement * pin.SE3(self.description.T_end_effector_tcp)
        self.tcp_frame = self.model.addFrame(pin.Frame("tcp", ee.parentJoint, ee_id, tcp_placement, pin.FrameType.OP_FRAME))
        for k in (1, 2):
            tip_link = f"j2s6s200_link_finger_tip_{k}"
            if not self.model.existFrame(tip_link):
                raise PlanningError(PlanningReason.BAD_INPUT, f"URDF {self.description.urdf_path}: finger link {tip_link} not found")
            tip_id = self.model.getFrameId(tip_link)
            tip = self.model.frames[tip_id]
            placement = tip.placement * pin.SE3(np.eye(3), FINGERTIP_IN_DISTAL_LINK)
            self.model.addFrame(pin.Frame(f"fingertip_{k}", tip.parentJoint, tip_id, placement, pin.FrameType.OP_FRAME))
        self.data = self.model.createData()
        self._lock = threading.RLock()

        self.limits = self._read_limits(urdf)
        self.home = np.array(self.description.home, dtype=float)
        self._check_home()
        # Clip bounds for the solver: continuous joints are free while iterating and unwrapped afterwards.
        self._clip_lower = np.where(self._continuous, -np.inf, self.limits.lower)
        self._clip_upper = np.where(self._continuous, np.inf, self.limits.upper)
        self._continuous_ranges = tuple(
            (int(i), float(self.limits.lower[i]), float(self.limits.upper[i])) for i in np.flatnonzero(self._continuous)
        )
        # Joint placements as plain arrays, for batched forward kinematics.
        self._joint_placements = np.stack([self.model.jointPlacements[j].homogeneous for j in self._joint_ids])
        self._shoulder = np.array(self.model.jointPlacements[self._joint_ids[0]].translation, dtype=float)
        # Upper bound of |TCP - joint 1 origin|: every link stretched in a line.
        self.reach = float(
            sum(np.linalg.norm(self.model.jointPlacements[j].translation) for j in self._joint_ids[1:])
            + np.linalg.norm(tcp_placement.translation)
        )
        self._restart_seeds = self._make_restart_seeds()

    # ------------------------------------------------------------------ model facts
    def _read_limits(self, urdf: str) -> JointLimits:
        root = ET.fromstring(urdf)
        by_name = {j.get("name"): j for j in root.findall("joint")}
        lower, upper = np.zeros(6), np.zeros(6)
        for i, name in enumerate(self.joint_names):
            limit = by_name[name].find("limit")
            if limit is None:
                raise PlanningError(PlanningReason.BAD_INPUT, f"URDF {self.description.urdf_path}: joint {name} has no <limit>")
            lower[i], upper[i] = float(limit.get("lower")), float(limit.get("upper"))
        return JointLimits(lower=lower, upper=upper, velocity=np.array(self.description.max_velocity, dtype=float))

    def _check_home(self) -> None:
        if np.any(self.home < self.limits.lower) or np.any(self.home > self.limits.upper):
            raise PlanningError(PlanningReason.JOINT_LIMITS, f"jaco2.toml [robot] home {self.home.tolist()} is outside the joint limits: fix the config")

    def _make_restart_seeds(self) -> np.ndarray:
        """Home first, then deterministic random configurations inside the limits (continuous joints in [-pi, pi])."""
        rng = np.random.default_rng(self.settings.restart_seed)
        lo = np.where(self._continuous, -np.pi, self.limits.lower)
        hi = np.where(self._continuous, np.pi, self.limits.upper)
        seeds = rng.uniform(lo, hi, size=(self.settings.restarts, 6))
        return np.vstack([self.home, seeds])

    def within_limits(self, q: np.ndarray, tolerance: float = 1e-9) -> bool:
        q = np.asarray(q, dtype=float)
        return bool(np.all(q >= self.limits.lower - tolerance) and np.all(q <= self.limits.upper + tolerance))

    def pin_q(self, q6: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Pinocchio configuration (nq = 9) of 6 joint angles (written into ``out`` when given)."""
        q = np.empty(self.model.nq) if out is None else out
        angles = np.asarray(q6, dtype=float).tolist()
        # Six scalars: Python's math beats numpy's per-call overhead in the IK inner loop.
        q[:] = [f(angles[j]) for f, j in self._q_recipe]
        return q

    def angles(self, q_pin: np.ndarray, reference: np.ndarray | None = None) -> np.ndarray:
        """6 joint angles of a Pinocchio configuration; continuous joints unwrapped nearest ``reference``."""
        q_pin = np.asarray(q_pin, dtype=float)
        out = np.empty(6)
        cont = self._continuous
        out[~cont] = q_pin[self._idx_q[~cont]]
        out[cont] = np.arctan2(q_pin[self._idx_q[cont] + 1], q_pin[self._idx_q[cont]])
        return self.unwrap(out, reference if reference is not None else np.zeros(6))

    def unwrap(self, q: np.ndarray, reference: np.ndarray) -> np.ndarray:
        """Move each continuous joint by whole turns to the angle nearest ``reference`` inside the limits."""
        q = np.array(q, dtype=float, copy=True)
        cont = self._continuous
        turns = np.round((reference[cont] - q[cont]) / _TWO_PI)
        value = q[cont] + turns * _TWO_PI
        lo, hi = self.limits.lower[cont], self.limits.upper[cont]
        value = np.where(value > hi, value - _TWO_PI, value)
        value = np.where(value < lo, value + _TWO_PI, value)
        q[cont] = value
        return q

    # ------------------------------------------------------------------ forward kinematics
    def fk(self, q: np.ndarray) -> np.ndarray:
        """4x4 T_base_tcp for 6 joint angles."""
        with self._lock:
            pin.forwardKinematics(self.model, self.data, self.pin_q(q))
            return pin.updateFramePlacement(self.model, self.data, self.tcp_frame).homogeneous

    def frame_pose(self, q: np.ndarray, frame: str) -> np.ndarray:
        """4x4 pose in the base frame of any model frame (link, joint, ``tcp``, ``fingertip_k``)."""
        if not self.model.existFrame(frame):
            raise PlanningError(PlanningReason.BAD_INPUT, f"frame {frame!r} is not in the robot model")
        with self._lock:
            pin.forwardKinematics(self.model, self.data, self.pin_q(q))
            return pin.updateFramePlacement(self.model, self.data, self.model.getFrameId(frame)).homogeneous

    def frame_positions(self, qs: np.ndarray, frames: tuple[str, ...]) -> np.ndarray:
        """Positions (N, len(frames), 3) of model frames for N configurations (N, 6) at once.

        The same chain as Pinocchio's forward kinematics (its joint and frame
        placements), evaluated with numpy over all configurations in one pass:
        checking every trajectory sample one Pinocchio call at a time would cost
        milliseconds per plan.
        """
        qs = np.atleast_2d(np.asarray(qs, dtype=float))
        n = qs.shape[0]
        groups: dict[int, list[tuple[int, np.ndarray]]] = {}
        for k, name in enumerate(frames):
            if not self.model.existFrame(name):
                raise PlanningError(PlanningReason.BAD_INPUT, f"frame {name!r} is not in the robot model")
            f = self.model.frames[self.model.getFrameId(name)]
            groups.setdefault(f.parentJoint, []).append((k, f.placement.homogeneous[:, 3]))
        c, s = np.cos(qs), np.sin(qs)
        out = np.empty((n, len(frames), 3))
        if 0 in groups:
            for k, point in groups[0]:
                out[:, k] = point[:3]
        world = np.broadcast_to(np.eye(4), (n, 4, 4))
        for i in range(6):
            world = world @ self._joint_placements[i]
            # Right-multiplying by Rz(q) mixes only the first two columns.
            x, y = world[:, :, 0].copy(), world[:, :, 1]
            world[:, :, 0] = x * c[:, i, None] + y * s[:, i, None]
            world[:, :, 1] = y * c[:, i, None] - x * s[:, i, None]
            if i + 1 in groups:
                ks, points = zip(*groups[i + 1])
                out[:, list(ks)] = (world[:, :3, :] @ np.stack(points, axis=1)).transpose(0, 2, 1)
        return out

    # ------------------------------------------------------------------ inverse kinematics
    def _solve(self, target: pin.SE3, theta0: np.ndarray, clip: bool) -> tuple[bool, np.ndarray, int, float]:
        """Damped least squares on the local SE(3) log error, one seed."""
        with self._lock:
            return self._iterate(target, theta0, clip)

    def _iterate(self, target: pin.SE3, theta0: np.ndarray, clip: bool) -> tuple[bool, np.ndarray, int, float]:
        st = self.settings
        model, data, tcp = self.model, self.data, self.tcp_frame
        lo, hi = self._clip_lower, self._clip_upper
        theta = np.array(theta0, dtype=float, copy=True)
        if clip:
            np.minimum(np.maximum(theta, lo, out=theta), hi, out=theta)
        damping = st.damping * np.eye(6)
        tolerance2 = st.tolerance**2
        max_step2 = st.max_step**2
        q = np.empty(model.nq)
        err2 = np.inf
        for it in range(st.max_iterations):
            self.pin_q(theta, out=q)
            pin.forwardKinematics(model, data, q)
            dM = pin.updateFramePlacement(model, data, tcp).actInv(target)
            err = pin.log6(dM).vector
            err2 = float(err @ err)
            if err2 < tolerance2:
                return True, theta, it, math.sqrt(err2)
            # d(log error)/dq = -Jlog6 * J_local; the signs cancel in the step below.
            B = pin.Jlog6(dM.inverse()) @ pin.computeFrameJacobian(model, data, q, tcp, pin.ReferenceFrame.LOCAL)
            # OpenCV's 6x6 LU: numpy.linalg.solve spends ~9 us in its Python wrapper, and IK runs it thousands of times per plan.
            step = B.T @ cv2.solve(B @ B.T + damping, err.reshape(6, 1), flags=cv2.DECOMP_LU)[1].ravel()
            norm2 = float(step @ step)
            if norm2 > max_step2:
                step *= st.max_step / math.sqrt(norm2)
            theta += step
            if clip:
                np.minimum(np.maximum(theta, lo, out=theta), hi, out=theta)
        return False, theta, st.max_iterations, math.sqrt(err2)

    def ik(self, T_base_tcp_target: np.ndarray, q_seed: np.ndarray) -> IKResult:
        """Joint angles that put the TCP frame at ``T_base_tcp_target``.

        Seeds: ``q_seed`` first, then home and deterministic restarts. Reasons:
        ``unreachable`` (beyond the reach sphere), ``joint_limits`` (a solution
        exists only outside the limits), ``no_convergence``.
        """
        T = np.asarray(T_base_tcp_target, dtype=float)
        q_seed = np.asarray(q_seed, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)) or q_seed.shape != (6,) or not np.all(np.isfinite(q_seed)):
            raise PlanningError(PlanningReason.BAD_INPUT, f"ik: expected a finite 4x4 pose and 6 seed angles, got shapes {T.shape} and {q_seed.shape}")
        distance = float(np.linalg.norm(T[:3, 3] - self._shoulder))
        if distance > self.reach:
            return IKResult(False, q_seed.copy(), PlanningReason.UNREACHABLE, 0, distance - self.reach)
        target = pin.SE3(T)
        total = 0
        best = (np.inf, q_seed.copy())
        for seed in (q_seed, *self._restart_seeds):
            ok, theta, its, err = self._solve(target, seed, clip=True)
            total += its
            if ok:
                return IKResult(True, self.unwrap(theta, q_seed), None, total, err)
            if err < best[0]:
                best = (err, theta)
        # Explain the failure: would the solver converge if the limits did not bind?
        ok, theta, its, err = self._solve(target, q_seed, clip=False)
        total += its
        if ok:
            return IKResult(False, self.unwrap(theta, q_seed), PlanningReason.JOINT_LIMITS, total, best[0])
        return IKResult(False, self.unwrap(best[1], q_seed), PlanningReason.NO_CONVERGENCE, total, best[0])

    def ik_near(self, T_base_tcp_target: np.ndarray, q_seed: np.ndarray) -> IKResult:
        """IK from ``q_seed`` alone, no restarts: for dense knots along a path, where a restart could jump to another branch."""
        target = pin.SE3(np.asarray(T_base_tcp_target, dtype=float))
        q_seed = np.asarray(q_seed, dtype=float)
        ok, theta, its, err = self._solve(target, q_seed, clip=True)
        if ok:
            # Small steps from a near seed stay on the seed's turn: unwrap only when a joint left its range.
            inside = all(lo <= theta[i] <= hi for i, lo, hi in self._continuous_ranges)
            return IKResult(True, theta if inside else self.unwrap(theta, q_seed), None, its, err)
        free, _, more, _ = self._solve(target, q_seed, clip=False)
        return IKResult(False, self.unwrap(theta, q_seed), PlanningReason.JOINT_LIMITS if free else PlanningReason.NO_CONVERGENCE, its + more, err)

    def ik_grasp(self, T_base_grasp: np.ndarray, q_seed: np.ndarray) -> tuple[IKResult, np.ndarray]:
        """IK for a grasp pose trying it and its closing-axis twin (yaw + pi), the one nearer the current wrist first.

        Returns the result and the grasp pose actually solved (one of the two).
        """
        T_base_grasp = np.asarray(T_base_grasp, dtype=float)
        candidates = self.grasp_candidates(T_base_grasp, q_seed)
        first = None
        for T in candidates:
            result = self.ik(tcp_from_grasp(T), q_seed)
            if result.success:
                return result, T
            first = first or (result, T)
        # Both failed: report the preferred candidate's reason (both normally share it).
        return first

    def grasp_candidates(self, T_base_grasp: np.ndarray, q_seed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The grasp and its yaw + pi twin, ordered by how little the wrist must turn from ``q_seed``."""
        flipped = flipped_grasp(T_base_grasp)
        closing_now = self.fk(q_seed)[:3, 1]  # TCP y = closing axis
        if float(np.dot(closing_now, T_base_grasp[:3, 0])) >= 0.0:
            return T_base_grasp, flipped
        return flipped, T_base_grasp

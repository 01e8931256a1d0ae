"""The Jaco2 arm through the kinova-ros driver: joint angles in, ``follow_joint_trajectory`` goals out.

Measured joint positions come from ``/<prefix>_driver/out/joint_angles``
(degrees, published by the driver at 10 Hz). Trajectories go to the
``/<prefix>/follow_joint_trajectory`` action server of kinova-ros
(``joint_trajectory_action_server``), which streams each point's velocity to
the arm at 100 Hz: every point therefore carries velocities (rad/s), computed
from the positions when the trajectory has none.

Every trajectory is checked before anything is sent (names, shape, finite
values, time stamps, the URDF's position limits, the jaco2.toml joint speed
limits, start at the measured position); a refused one raises HardwareError
and nothing moves. Afterwards ``status()`` turns the action's state into a
MotionStatus with a reason the tree can act on: ``goal_rejected``,
``driver_error`` (aborted short of the end), ``not_arrived`` (the driver said
succeeded, the joints are not at the end), ``timeout`` (no answer, no joint
angles, or the motion overran), ``connection_lost``.

The adapter never cancels a trajectory goal, nor sends one while another is
active: kinova-ros' trajectory server answers both by publishing an empty
trajectory, whose ``points[0]`` the driver's trajectory controller reads
(kinova-ros #191: the driver process dies). It halts the arm with the
driver's ``in/stop`` instead (stop, every fault, a lost connection on its
return, shutdown): stopped, the driver ignores the velocities the controller
still streams, and the server ends the goal by its clock. The next trajectory
waits for that goal to end, then calls ``in/start``, then is sent.
"""
from __future__ import annotations

import threading
import time
import xml.etree.ElementTree as ET

import numpy as np

from hardware.errors import HardwareError, HardwareReason
from hardware.kinova.actionlib import ABORTED, ACTIVE, PENDING, REJECTED, SUCCEEDED, ActionClient, GoalHandle
from hardware.kinova.bridge import Bridge
from hardware.kinova.driver import DriverNode
from hardware.kinova.units import radians_from_degrees, ros_duration
from hardware.robot_description import RobotDescription, load_description
from hardware.trajectory_check import checked_trajectory, refuse
from hardware.types import JointLimits, JointTrajectory, MotionState, MotionStatus

START_TOLERANCE = 0.10  # rad; a trajectory must start this close to the measured position
VELOCITY_TOLERANCE = 1.02  # samples may imply 2 % above the joint speed limit (rounding in the planner's chords)
STATE_MAX_AGE_S = 1.0  # the driver publishes joint angles at 10 Hz; a second of silence means it is gone
ACCEPT_TIMEOUT_S = 3.0  # the action server accepts within milliseconds; it also reports status every 0.2 s
OVERRUN_FACTOR, OVERRUN_MARGIN_S = 2.0, 4.0  # kinova-ros aborts at 2 x duration + 3 s; give up just after it
# kinova-ros' trajectory server succeeds by the clock (start + the last time_from_start, goal constraints
# unchecked), and velocity streaming is known to stop short: success counts only with the measured joints
# this close to the trajectory's last point.
ARRIVAL_TOLERANCE = 0.05  # rad
ARRIVAL_SETTLE_S = 0.5  # after the end, how long the joints may take to come within the tolerance


def urdf_joint_limits(description: RobotDescription) -> JointLimits:
    """Position limits of the arm joints from the URDF (continuous joints: the URDF's +-2 pi), speeds from jaco2.toml."""
    root = ET.fromstring(description.urdf_text())
    joints = {j.get("name"): j for j in root.findall("joint")}
    lower, upper = [], []
    for name in description.arm_joints:
        limit = joints[name].find("limit") if name in joints else None
        if limit is None or limit.get("lower") is None or limit.get("upper") is None:
            raise HardwareError(HardwareReason.BAD_URDF, f"{description.urdf_path}: joint {name} has no <limit lower upper>")
        lower.append(float(limit.get("lower")))
        upper.append(float(limit.get("upper")))
    return JointLimits(lower=np.array(lower), upper=np.array(upper), velocity=np.array(description.max_velocity, dtype=float))


class KinovaArm:
    """Implements hardware.interfaces.Arm over rosbridge."""

    def __init__(self, bridge: Bridge, driver: DriverNode, description: RobotDescription | None = None):
        description = description or load_description()
        self.joint_names = tuple(description.arm_joints)
        self.limits = urdf_joint_limits(description)
        self._bridge = bridge
        self._driver = driver
        self._angles_topic = driver.topic("out/joint_angles")
        self._lock = threading.RLock()
        self._measured: np.ndarray | None = None
        self._measured_at = 0.0
        self._trajectory: JointTrajectory | None = None
        self._goal_message: dict | None = None  # built, waiting for in/start before it is sent
        self._goal: GoalHandle | None = None
        # (goal, its latest possible end): active when the connection dropped, halted with in/stop on return
        self._orphan: tuple[GoalHandle, float] | None = None
        self._accepted_at: float | None = None
        self._state = MotionState.IDLE
        self._reason: HardwareReason | None = None
        self._detail = ""
        self._elapsed = 0.0
        self._max_error = 0.0
        self._action = ActionClient(bridge, f"/{driver.prefix}/follow_joint_trajectory",
                                    "control_msgs/FollowJointTrajectoryAction")
        bridge.subscribe(self._angles_topic, "kinova_msgs/JointAngles", self._joint_angles)
        bridge.on_lost(self._connection_lost)
        bridge.on_back(self._connection_back)

    # -- measurements -------------------------------------------------------------------------------
    def _joint_angles(self, msg: dict) -> None:
        try:
            degrees = [float(msg[f"joint{i + 1}"]) for i in range(len(self.joint_names))]
        except (KeyError, TypeError, ValueError):
            return  # a malformed message is not a measurement; the staleness check reports silence
        with self._lock:
            self._measured = radians_from_degrees(degrees)
            self._measured_at = time.monotonic()

    @property
    def connected(self) -> bool:
        """Whether the rosbridge connection is up now (roslibpy reconnects by itself after a loss)."""
        return self._bridge.connected

    @property
    def has_measurement(self) -> bool:
        return self._measured is not None

    @property
    def action_server_seen(self) -> bool:
        return self._action.last_status is not None

    def joint_positions(self) -> np.ndarray:
        """The latest measured joint angles (rad).

        After a connection loss this is the last measurement; ``execute`` refuses
        stale measurements, so nothing planned from it can move the arm.
        """
        with self._lock:
            if self._measured is None:
                raise HardwareError(HardwareReason.TIMEOUT, f"no joint angles received on {self._angles_topic}: is the kinova driver running?")
            return self._measured.copy()

    def _fresh_measurement(self) -> np.ndarray:
        with self._lock:
            age = time.monotonic() - self._measured_at
            if self._measured is None or age > STATE_MAX_AGE_S:
                raise HardwareError(HardwareReason.TIMEOUT, f"trajectory refused: no joint angles on {self._angles_topic} for {age:.1f} s "
                                               f"(the driver publishes at 10 Hz): is the driver running?")
            return self._measured.copy()

    # -- validation ---------------------------------------------------------------------------------
    def validated(self, trajectory: JointTrajectory, measured: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(times, positions, velocities) of a trajectory that passed every check; HardwareError otherwise."""
        times, positions, velocities = checked_trajectory(trajectory, self.joint_names, self.limits, VELOCITY_TOLERANCE,
                                                          min_samples=2)
        if velocities is None:
            velocities = np.gradient(positions, times, axis=0)
        offset = np.abs(positions[0] - measured)
        if np.any(offset > START_TOLERANCE):
            j = int(np.argmax(offset))
            refuse(HardwareReason.START_MISMATCH, f"it starts {offset[j]:.3f} rad away from the measured {self.joint_names[j]} "
                                           f"(tolerance {START_TOLERANCE} rad): plan from arm.joint_positions()")
        return times, positions, velocities

    def _goal_for(self, times: np.ndarray, positions: np.ndarray, velocities: np.ndarray) -> dict:
        points = [{"positions": p.tolist(), "velocities": v.tolist(), "accelerations": [], "effort": [],
                   "time_from_start": ros_duration(float(t))} for t, p, v in zip(times, positions, velocities)]
        return {"trajectory": {"header": {"stamp": {"secs": 0, "nsecs": 0}, "frame_id": ""},
                               "joint_names": list(self.joint_names), "points": points},
                "path_tolerance": [], "goal_tolerance": [], "goal_time_tolerance": {"secs": 0, "nsecs": 0}}

    # -- commands -----------------------------------------------------------------------------------
    def execute(self, trajectory: JointTrajectory) -> None:
        if not self._bridge.connected:
            raise HardwareError(HardwareReason.CONNECTION_LOST, f"trajectory refused: rosbridge at {self._bridge.url} is not connected")
        times, positions, velocities = self.validated(trajectory, self._fresh_measurement())
        goal = self._goal_for(times, positions, velocities)
        with self._lock:
            if self._running(self._goal) is not None and not self._driver.stopped:
                self._halt(self._goal)  # a new goal would pre-empt it (the empty trajectory): halt, wait for its end
            self._trajectory = JointTrajectory(self.joint_names, times, positions, velocities)
            self._goal_message, self._goal = goal, None
            self._accepted_at = None
            self._elapsed, self._max_error = 0.0, 0.0
            self._state, self._reason, self._detail = MotionState.MOVING, None, ""
            self._advance()

    def _fault(self, reason: HardwareReason, detail: str) -> None:
        self._state, self._reason, self._detail = MotionState.FAULT, reason, detail
        self._goal_message = None

    def _running(self, goal: GoalHandle | None) -> tuple[GoalHandle, float] | None:
        """(goal, the latest it can end: the server ends goals by the clock) if it is not known to be done."""
        if goal is None or goal.done:
            return None
        return goal, goal.sent_at + OVERRUN_FACTOR * self._trajectory.duration + OVERRUN_MARGIN_S

    def _halt(self, goal: GoalHandle | None) -> None:
        """Halt the arm with ``in/stop`` and leave ``goal`` to end on the server by its clock (never a cancel:
        see the module's docstring); the driver's next ``in/start``, and so the next goal, waits for that end."""
        self._driver.stop(halted=self._running(goal))

    def _advance(self) -> None:
        """Move the current command along (send after in/start, follow the goal's state); caller holds the lock."""
        if self._state != MotionState.MOVING:
            return
        now = time.monotonic()
        if self._goal_message is not None:
            goal, problem = self._driver.send_when_ready(self._action, self._goal_message)
            if problem is not None:
                self._fault(problem.reason, str(problem))
                return
            if goal is None:
                return
            self._goal, self._goal_message = goal, None
        goal, duration = self._goal, self._trajectory.duration
        if goal.state in (SUCCEEDED, ABORTED):
            # Judged once a measurement newer than the result came (a plan from joint_positions() then starts
            # right): arrived at the end or not. kinova-ros succeeds by the clock, and aborts at the end time a
            # goal whose joints still move a little (its controller never fills desired velocities), so neither
            # state says whether the arm is there.
            if self._measured_at > goal.ended_at:
                self._judge_arrival(goal, duration, settling=now - goal.ended_at < ARRIVAL_SETTLE_S)
            elif now - goal.ended_at > STATE_MAX_AGE_S:
                self._fault(HardwareReason.TIMEOUT, f"no joint angles on {self._angles_topic} after the trajectory ended")
            return
        if goal.state == REJECTED:
            self._fault(HardwareReason.GOAL_REJECTED, f"the driver rejected the trajectory ({goal.text or 'no reason given'})")
            return
        if goal.done:  # preempted, recalled or lost without our asking
            self._fault(HardwareReason.DRIVER_ERROR, f"the trajectory ended as {goal.state_name} ({goal.text or 'no reason given'})")
            return
        if goal.state in (None, PENDING):
            if now - goal.sent_at > ACCEPT_TIMEOUT_S:
                self._halt(goal)
                self._fault(HardwareReason.TIMEOUT, f"the driver did not accept the trajectory within {ACCEPT_TIMEOUT_S:g} s "
                            f"(is joint_trajectory_action_server running?)")
            return
        if goal.state == ACTIVE and self._accepted_at is None:
            self._accepted_at = now
        self._elapsed = now - (self._accepted_at if self._accepted_at is not None else goal.sent_at)
        if now - self._measured_at > STATE_MAX_AGE_S:
            self._halt(goal)
            self._fault(HardwareReason.TIMEOUT, f"no joint angles on {self._angles_topic} for {now - self._measured_at:.1f} s "
                                                "during the trajectory")
            return
        error = float(np.max(np.abs(self._trajectory.sample(min(self._elapsed, duration)) - self._measured)))
        self._max_error = max(self._max_error, error)
        if self._elapsed > OVERRUN_FACTOR * duration + OVERRUN_MARGIN_S:
            self._halt(goal)
            self._fault(HardwareReason.TIMEOUT, f"the trajectory of {duration:.1f} s has not finished after {self._elapsed:.1f} s")

    def _judge_arrival(self, goal: GoalHandle, duration: float, settling: bool) -> None:
        """SUCCEEDED when the measured joints reached the trajectory's end, whether the driver said succeeded or
        aborted; otherwise, once ``settling`` is over, ``not_arrived`` (it said succeeded) or ``driver_error``."""
        offset = self._trajectory.positions[-1] - self._measured
        offset = np.abs((offset + np.pi) % (2 * np.pi) - np.pi)  # continuous joints: a full turn is no offset
        j = int(np.argmax(offset))
        if offset[j] <= ARRIVAL_TOLERANCE:
            self._state, self._elapsed = MotionState.SUCCEEDED, duration
        elif settling:
            return
        elif goal.state == SUCCEEDED:
            self._fault(HardwareReason.NOT_ARRIVED,
                        f"the driver reported success, but {self.joint_names[j]} is {offset[j]:.3f} rad short of the "
                        f"trajectory's end (tolerance {ARRIVAL_TOLERANCE} rad)")
        else:
            self._fault(HardwareReason.DRIVER_ERROR, f"the driver aborted the trajectory ({goal.text or 'no reason given'})")

    def status(self) -> MotionStatus:
        with self._lock:
            self._advance()
            return MotionStatus(self._state, self._elapsed, self._max_error, self._reason, self._detail)

    def stop(self) -> None:
        """Halt the arm with the driver's ``in/stop``; never raises (nothing can be sent while disconnected: the
        goal then runs on, and is halted when the connection returns)."""
        with self._lock:
            if self._state == MotionState.MOVING:
                self._state, self._reason, self._detail = MotionState.STOPPED, HardwareReason.STOPPED, "halted by stop()"
            self._goal_message = None
            halted = self._running(self._goal)
        self._driver.stop(halted=halted)

    # -- connection events (roslibpy's thread) ------------------------------------------------------
    def _connection_lost(self) -> None:
        with self._lock:
            self._driver.connection_lost()
            if self._state == MotionState.MOVING:
                self._orphan = self._running(self._goal)
                self._fault(HardwareReason.CONNECTION_LOST, f"rosbridge at {self._bridge.url} dropped during the trajectory "
                            f"(it is not resent; the adapter halts the arm with in/stop on reconnect)")

    def _connection_back(self) -> None:
        with self._lock:
            orphan, self._orphan = self._orphan, None
        if orphan is not None:
            self._driver.stop(halted=orphan)

    def release(self) -> None:
        """On shutdown: halt the arm with ``in/stop`` if a goal of this adapter may still run (best effort, never
        raises). Whatever state the adapter thinks it is in (a fault or a stop may have raced with the driver),
        a goal not known to be done is halted: once the connection closes, nothing else would stop it."""
        with self._lock:
            self._goal_message = None
            if self._state == MotionState.MOVING:
                self._state, self._reason, self._detail = MotionState.STOPPED, HardwareReason.STOPPED, "halted by stop()"
            running = self._running(self._goal) is not None or self._orphan is not None
            self._orphan = None
        if running:
            self._driver.stop()

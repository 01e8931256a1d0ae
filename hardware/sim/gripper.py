"""The simulated two-finger Jaco2 gripper, with the settings measured to make pybullet grasps hold.

The proximal finger joints are position-controlled towards the commanded
angle at the configured closing speed (about 1 rad/s) with a low torque limit
(about 0.12 N m, so the grip force is predictable); each distal tip follows
half its proximal angle. When the closing fingers stop (on an object or fully
closed) each finger's target is set to its current angle + 0.05 rad, so the
fingers keep a steady squeeze instead of pushing the object around. A close
command's force sets the torque the fingers hold with from then on; they close
at no more than the nominal torque, since a harder closing pushes objects about.
While they hold, the world's contact solver runs [physics] hold_solver_iterations
(it delivers no more than about 2 N of grip at the usual 50); the next command
restores them. See shared/reference/sim-gripper.md for the measurements behind
these numbers.
"""
from __future__ import annotations

import numpy as np
import pybullet

from hardware.errors import HardwareReason
from hardware.robot_description import finger_angle_from_opening, load_description, opening_from_finger_angle
from hardware.types import GripperStatus

SQUEEZE = 0.05  # rad beyond the stall angle, kept as target after closing
STILL_SPEED = 0.02  # rad/s; fingers slower than this count as stopped
STILL_STEPS = 12  # consecutive slow control steps before the fingers count as stopped
MIN_MOTION_S = 0.1  # fingers are "moving" at least this long after a command (they start from rest)
# A command is over after this long even if the fingers never come to rest (an object swinging in the grip
# keeps them twitching); the full stroke at the closing speed takes about 1.4 s.
MAX_MOTION_S = 2.0
REACHED = 0.01  # rad from the target counts as arrived
OPEN_TORQUE = 0.5  # N m; opening needs no force control
TIP_TORQUE = 1.0  # N m; stiff enough that the tips follow their coupling
EMPTY_MARGIN = 0.05  # rad short of fully closed: stopped earlier than that means something is between the fingers
TORQUE_RANGE = (0.05, 0.5)  # N m, finger torque limits a force request maps into


class SimGripper:
    """Two proximal finger joints with coupled tips on the arm's body; implements hardware.interfaces.Gripper."""

    def __init__(self, world, body: int, fingers: list[int], tips: list[int], ignored_bodies: set[int]):
        cfg = load_description().config["gripper"]
        self._world = world
        self._body = body
        self._fingers = list(fingers)
        self._tips = list(tips)
        self._ignored_bodies = set(ignored_bodies)  # the robot itself and the table
        self.max_opening = float(cfg["max_opening"])
        self._closed_angle = float(cfg["closed_angle"])
        self._coupling = float(cfg["tip_coupling"])
        self._speed = float(cfg["closing_speed"])
        self._torque_limit = float(cfg["finger_torque_limit"])
        self._default_force = float(cfg["default_force"])
        self._hold_iterations = int(world.physics["hold_solver_iterations"])
        self._targets = np.zeros(len(fingers))
        self._torque = OPEN_TORQUE
        self._hold_torque = OPEN_TORQUE
        self._closing = False
        self._moving = False
        self._still_steps = 0
        self._command_step = 0
        for joint in self._fingers + self._tips:
            pybullet.resetJointState(body, joint, 0.0, 0.0, physicsClientId=world.client)
        world.add_controller(self._control)

    def finger_angles(self) -> np.ndarray:
        states = pybullet.getJointStates(self._body, self._fingers, physicsClientId=self._world.client)
        return np.array([s[0] for s in states])

    def open(self, width: float | None = None) -> None:
        width = self.max_opening if width is None else float(np.clip(width, 0.0, self.max_opening))
        self._start(float(finger_angle_from_opening(width)), OPEN_TORQUE, closing=False)

    def close(self, force: float | None = None) -> None:
        """Close until the fingers stall; ``force`` (N) scales the finger torque limit around the measured default."""
        force = self._default_force if force is None else max(float(force), 0.0)
        torque = float(np.clip(self._torque_limit * force / self._default_force, *TORQUE_RANGE))
        # Close at no more than the measured nominal torque (a harder closing pushes objects about);
        # the requested force is applied once the fingers have stalled on the object.
        self._start(self._closed_angle, min(torque, self._torque_limit), closing=True)
        self._hold_torque = torque

    def _start(self, angle: float, torque: float, closing: bool) -> None:
        self._world.set_solver_iterations()
        self._targets = np.full(len(self._fingers), angle)
        self._torque = torque
        self._closing = closing
        self._moving = True
        self._still_steps = 0
        self._command_step = self._world.steps

    def _contact_fingers(self) -> int:
        """How many fingers (proximal or tip link) touch a body that is not part of the robot or the table."""
        touching = 0
        for proximal, tip in zip(self._fingers, self._tips):
            for link in (proximal, tip):
                contacts = pybullet.getContactPoints(bodyA=self._body, linkIndexA=link, physicsClientId=self._world.client)
                if any(c[2] not in self._ignored_bodies for c in contacts):
                    touching += 1
                    break
        return touching

    def status(self) -> GripperStatus:
        angles = self.finger_angles()
        opening = float(opening_from_finger_angle(float(np.mean(angles))))
        holds = False
        reason = None
        if self._closing and not self._moving:
            stopped_short = float(np.mean(angles)) < self._closed_angle - EMPTY_MARGIN
            holds = stopped_short and self._contact_fingers() == len(self._fingers)
            reason = None if holds else HardwareReason.CLOSED_EMPTY
        return GripperStatus(opening=opening, moving=self._moving, holds_object=holds, reason=reason)

    def _control(self) -> None:
        client = self._world.client
        angles = self.finger_angles()
        if self._moving:
            speeds = np.array([s[1] for s in pybullet.getJointStates(self._body, self._fingers, physicsClientId=client)])
            arrived = np.all(np.abs(angles - self._targets) < REACHED)
            self._still_steps = self._still_steps + 1 if np.all(np.abs(speeds) < STILL_SPEED) else 0
            elapsed = (self._world.steps - self._command_step) * self._world.dt
            still = elapsed >= MIN_MOTION_S and self._still_steps >= STILL_STEPS
            if arrived or still or elapsed >= MAX_MOTION_S:
                self._moving = False
                if self._closing:
                    self._targets = angles + SQUEEZE
                    self._torque = self._hold_torque
                    self._world.set_solver_iterations(self._hold_iterations)
        for joint, target in zip(self._fingers, self._targets):
            pybullet.setJointMotorControl2(self._body, joint, pybullet.POSITION_CONTROL, targetPosition=float(target),
                                           force=self._torque, maxVelocity=self._speed, physicsClientId=client)
        for joint, angle in zip(self._tips, angles):
            pybullet.setJointMotorControl2(self._body, joint, pybullet.POSITION_CONTROL,
                                           targetPosition=float(self._coupling * angle), force=TIP_TORQUE,
                                           physicsClientId=client)

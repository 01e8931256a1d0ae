"""The pybullet physics client of the workcell: physics settings, the table and the simulated clock.

Everything in the simulation advances through :meth:`SimWorld.advance`, which
runs the registered controllers (arm, gripper) before every physics step, so
control and physics stay in lockstep at the configured rate (240 Hz). With
``realtime`` the loop sleeps so that simulated time never runs ahead of the
wall clock (for watching it in the GUI); otherwise it runs as fast as it can.
"""
from __future__ import annotations

import math
import time
from typing import Callable

import pybullet

from hardware.robot_description import load_description

GRAVITY = 9.81  # m/s^2
TABLE_THICKNESS = 0.05  # m
TABLE_RGBA = (0.55, 0.55, 0.55, 1.0)
PACING_SLACK_S = 0.1  # realtime mode: simulated time may lag the wall clock this much before pacing restarts


GUI_CAMERA_DISTANCE, GUI_CAMERA_YAW, GUI_CAMERA_PITCH = 1.0, 0.0, -50.0  # m, deg, deg

class SimWorld:
    """One pybullet client with the workcell's physics settings and a table whose top is z = 0."""

    def __init__(self, gui: bool = False, realtime: bool = False, with_table: bool = True):
        cfg = load_description().config
        self.physics = cfg["physics"]
        self.rate_hz = int(self.physics["rate_hz"])
        self.dt = 1.0 / self.rate_hz
        self.realtime = realtime
        self.client = pybullet.connect(pybullet.GUI if gui else pybullet.DIRECT)
        if self.client < 0:
            raise RuntimeError("pybullet could not start a physics client (is a display available for --gui?)")
        self._connected = True
        pb = pybullet
        pb.resetSimulation(physicsClientId=self.client)
        pb.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=self.client)
        pb.setPhysicsEngineParameter(
            fixedTimeStep=self.dt,
            numSolverIterations=int(self.physics["solver_iterations"]),
            deterministicOverlappingPairs=1,
            physicsClientId=self.client,
        )
        if gui:
            pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=self.client)
            # pybullet's default view shows the workcell small in a corner: face the arm across the table.
            cx, cy = cfg["workcell"]["table_centre"]
            pb.resetDebugVisualizerCamera(cameraDistance=GUI_CAMERA_DISTANCE, cameraYaw=GUI_CAMERA_YAW,
                                          cameraPitch=GUI_CAMERA_PITCH, cameraTargetPosition=[cx, cy, 0.0],
                                          physicsClientId=self.client)
        self.steps = 0
        self._controllers: list[Callable[[], None]] = []
        self._owed_steps = 0.0
        self._wall_start: float | None = None
        self._sim_start = 0.0
        self.table_id = self._create_table(cfg["workcell"]) if with_table else -1

    def _create_table(self, workcell: dict) -> int:
        sx, sy = workcell["table_size"]
        cx, cy = workcell["table_centre"]
        half = [sx / 2.0, sy / 2.0, TABLE_THICKNESS / 2.0]
        col = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half, physicsClientId=self.client)
        vis = pybullet.createVisualShape(pybullet.GEOM_BOX, halfExtents=half, rgbaColor=TABLE_RGBA, physicsClientId=self.client)
        body = pybullet.createMultiBody(0.0, col, vis, basePosition=[cx, cy, -TABLE_THICKNESS / 2.0], physicsClientId=self.client)
        pybullet.changeDynamics(body, -1, lateralFriction=float(self.physics["lateral_friction"]), physicsClientId=self.client)
        return body

    def apply_contact_friction(self, body: int, link: int = -1) -> None:
        """Friction settings that make the fingers grasp (see shared/reference/sim-gripper.md)."""
        pybullet.changeDynamics(
            body,
            link,
            lateralFriction=float(self.physics["lateral_friction"]),
            spinningFriction=float(self.physics["spinning_friction"]),
            rollingFriction=float(self.physics["rolling_friction"]),
            physicsClientId=self.client,
        )

    def set_solver_iterations(self, iterations: int | None = None) -> None:
        """The contact solver's iterations per step; None restores [physics] solver_iterations."""
        n = int(self.physics["solver_iterations"]) if iterations is None else int(iterations)
        pybullet.setPhysicsEngineParameter(numSolverIterations=n, physicsClientId=self.client)

    def add_controller(self, controller: Callable[[], None]) -> None:
        """Call ``controller()`` before every physics step."""
        self._controllers.append(controller)

    def now(self) -> float:
        """Simulated seconds since the world was created."""
        return self.steps * self.dt

    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds of simulated time pass (a whole number of steps; remainders carry over)."""
        if not math.isfinite(dt) or dt < 0:
            raise ValueError(f"advance(dt): dt must be a finite number of seconds >= 0, got {dt}")
        self._owed_steps += dt * self.rate_hz
        n = int(math.floor(self._owed_steps + 1e-9))
        self._owed_steps -= n
        self.step(n)

    def step(self, n: int = 1) -> None:
        """Run ``n`` control + physics steps."""
        for _ in range(n):
            for controller in self._controllers:
                controller()
            pybullet.stepSimulation(physicsClientId=self.client)
            self.steps += 1
            if self.realtime:
                self._pace()

    def _pace(self) -> None:
        if self._wall_start is None:
            self._wall_start, self._sim_start = time.monotonic(), self.now()
        ahead = (self.now() - self._sim_start) - (time.monotonic() - self._wall_start)
        if ahead > 0:
            time.sleep(ahead)
        elif ahead < -PACING_SLACK_S:
            # The caller paused (e.g. perception); start pacing afresh instead of racing to catch up.
            self._wall_start, self._sim_start = time.monotonic(), self.now()

    def close(self) -> None:
        if self._connected:
            pybullet.disconnect(physicsClientId=self.client)
            self._connected = False

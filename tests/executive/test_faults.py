"""Fault injection through the real tree in simulation: a camera without frames, a failing grasp network or
detector, IK that finds nothing, an arm fault in the middle of a trajectory, a bug that raises inside a leaf mid-grasp.

For each: the instruction's one result names the fault's reason, the arm is left stopped, and once the
fault clears the next instruction grasps its object. Faults are injected by wrapping the real component;
everything else is the product. (The rosbridge connection dropping mid-cycle on the Kinova backend is
tests/hardware/test_kinova_cycle.py.)
"""
from __future__ import annotations

import numpy as np
import pytest

from hardware.errors import HardwareReason
from hardware.types import MotionState, MotionStatus
from motion.errors import PlanningError


class Fault:
    """A real component with a fault that can be cleared: ``active`` decides whether calls are sabotaged."""

    def __init__(self, real):
        self.real = real
        self.active = True

    def __getattr__(self, name):
        return getattr(self.real, name)


class DarkCamera(Fault):
    def capture(self):
        return None if self.active else self.real.capture()


class BrokenNetwork(Fault):
    def predict(self, frame):
        if self.active:
            raise RuntimeError("injected: inference failed (out of memory)")
        return self.real.predict(frame)


class BrokenDetector(Fault):
    def find(self, frame, category):
        if self.active:
            raise RuntimeError("injected: detector crashed")
        return self.real.find(frame, category)


class NoIk(Fault):
    def plan(self, *args, **kwargs):
        if self.active:
            raise PlanningError("unreachable", "injected: IK found no solution")
        return self.real.plan(*args, **kwargs)


class GripperBug(Fault):
    """Once the fingers have been told to close, reading their state raises: a bug inside a leaf's own update
    (not a worker job), which py_trees lets out of the tick."""

    def __init__(self, real):
        super().__init__(real)
        self.closed = False

    def close(self, force=None):
        self.closed = True
        self.real.close(force)

    def status(self):
        if self.active and self.closed:
            raise RuntimeError("injected: finger state unreadable")
        return self.real.status()


class FaultingArm(Fault):
    """Each trajectory reports a fault a third of the way through, while the real arm goes on moving: the
    executive itself must stop it (as on a real arm whose adapter saw a fault it cannot vouch for)."""

    def __init__(self, real, now):
        super().__init__(real)
        self.now = now
        self.started = None
        self.faults = 0

    def execute(self, trajectory):
        self.real.execute(trajectory)
        self.started, self.duration = self.now(), trajectory.duration

    def status(self) -> MotionStatus:
        status = self.real.status()
        if self.active and self.started is not None and status.state == MotionState.MOVING \
                and self.now() - self.started > self.duration / 3:
            self.faults += 1
            self.started = None
            return MotionStatus(MotionState.FAULT, status.elapsed, status.max_tracking_error, HardwareReason.DRIVER_ERROR,
                                "injected abort")
        return status


def camera(stack):
    stack.robot.camera = fault = DarkCamera(stack.robot.camera)
    return fault


def network(stack):
    stack.grasp_net = fault = BrokenNetwork(stack.grasp_net)
    return fault


def detector(stack):
    stack.detector = fault = BrokenDetector(stack.detector)
    return fault


def ik(stack):
    stack.planner = fault = NoIk(stack.planner)
    return fault


def gripper(stack):
    stack.robot.gripper = fault = GripperBug(stack.robot.gripper)
    return fault


def arm(stack):
    stack.robot.arm = fault = FaultingArm(stack.robot.arm, stack.robot.now)
    return fault


FAULTS = [  # (injector, the instruction, the reason its result must give)
    (camera, "click", "no_frame"),
    (network, "click", "internal_error"),
    (detector, "grasp", "internal_error"),
    (ik, "click", "unreachable"),
    (arm, "click", "driver_error"),
    (gripper, "click", "internal_error"),
]


@pytest.mark.parametrize("inject, op, reason", FAULTS, ids=[f[0].__name__ for f in FAULTS])
def test_a_fault_ends_in_its_reason_with_the_arm_stopped_and_the_next_instruction_grasps(make_harness, inject, op,
                                                                                         reason, capfd):
    injected = {}
    h = make_harness(wrap=lambda stack: injected.setdefault("fault", inject(stack)))
    fault = injected["fault"]
    category = h.sim.objects[0].category
    instruction = h.click_on() if op == "click" else f"grasp {category}"
    h.send(instruction)
    first = h.until_result(1, max_ticks=6000)
    assert not first["success"] and first["reason"] == reason, first
    assert len(h.of("result", id=1)) == 1
    real_arm = h.stack.robot.arm.real if isinstance(h.stack.robot.arm, Fault) else h.stack.robot.arm
    assert real_arm.status().state != MotionState.MOVING
    held = real_arm.joint_positions()
    h.runner.run_until(lambda: False, 15)
    assert np.max(np.abs(real_arm.joint_positions() - held)) < 1e-3  # stopped, and it stays so
    if inject is arm:
        assert fault.faults >= 1 and [e for e in h.of("stage", status="failure") if e["kind"] == "execute"
                                      or e["kind"] == "go_home"]

    fault.active = False
    h.send(instruction)
    second = h.until_result(2, max_ticks=6000)
    assert second["success"], second
    err = capfd.readouterr().err
    assert "Traceback" not in err  # a fault is reported in one line, never as a traceback

"""What every leaf of the grasp tree shares: the stack from ``setup``, reason codes, stage events, a worker.

Conventions the leaves follow (py_trees idioms):

- ``__init__`` takes plain configuration (typed input ports with defaults
  carry the per-node settings written in the tree file).
- ``setup(stack=...)`` receives the :class:`executive.stack.Stack`.
- ``initialise`` starts work (a worker job or a command to the robot),
  ``update`` polls and returns at once, ``terminate(INVALID)`` cancels.
- A FAILURE writes its reason code (a registry member) to the leaf's ``reason``
  output port, and to the stage's end event. The tree file wires that port to
  the key its recovery nodes read (Nav2's ``error_code_id`` ports), like
  ``reason="{reason}"``; the loader refuses a leaf below a recovery node whose
  failures that node would not see.
- What a leaf wants in the cycle's result it puts in its stage's end event
  (``report``); executive.results assembles the result from those events.
"""
from __future__ import annotations

import sys
import time
from concurrent.futures import Future
from typing import Any, Callable

import py_trees
from py_trees.common import Status
from py_trees.ports import BehaviourWithPorts, PortInformation

from executive.errors import CycleReason, bug_line
from hardware.errors import HardwareError, ReasonCode
from motion.errors import PlanningError
from perception.errors import PerceptionError

REASON_PORT = "reason"
NO_REASON = ""  # what a reason key holds before anything failed (ports carry no None)


def stage_label(name: str) -> str:
    """The node's own name without the parent prefix the XML parser adds ("Attempt.Perceive" -> "Perceive")."""
    return name.rsplit(".", 1)[-1]


class StageBehaviour(BehaviourWithPorts):
    """Base of the project's leaves (abstract: declares no ports, so it is not registered as a tag).

    Subclasses set ``STAGE`` to the stage name used in events (None: no stage
    events, for guards and the instruction wait). Every concrete leaf gets the
    ``reason`` output port besides those it declares.
    """

    STAGE: str | None = None

    def __init_subclass__(cls, **kwargs: Any):
        if "OUTPUT_PORTS" in cls.__dict__:
            cls.OUTPUT_PORTS = {**cls.OUTPUT_PORTS, REASON_PORT: PortInformation(
                str, required=False, description="the reason code of this leaf's last failure, for the recovery nodes")}
        super().__init_subclass__(**kwargs)

    def __init__(self, name: str, **kwargs: Any):
        super().__init__(name=name, **kwargs)
        self.stack = None
        self.reason = ""
        self.message = ""
        self._future: Future | None = None
        self._t0_wall: float | None = None
        self._t0_robot = 0.0
        self._report: dict[str, Any] = {}
        self.label = stage_label(name)

    def setup(self, **kwargs: Any) -> None:
        if "stack" not in kwargs:
            raise RuntimeError(f"{self.label}: setup needs stack=<executive.stack.Stack>")
        self.stack = kwargs["stack"]

    # -- reason codes -------------------------------------------------------------------------
    def fail(self, reason: ReasonCode, message: str = "") -> Status:
        """Record why this leaf failed and return FAILURE."""
        self.reason, self.message = reason, message or reason
        self._set_output(REASON_PORT, reason)
        self.feedback_message = f"{reason}: {self.message}"
        return Status.FAILURE

    def report(self, **fields: Any) -> None:
        """Fields for this stage's end event (JSON-able), where the cycle's result takes them from."""
        self._report.update(fields)

    # -- non-blocking work --------------------------------------------------------------------
    def start_work(self, fn: Callable, *args: Any) -> None:
        """Run ``fn(*args)`` on the stack's worker thread; ``poll_work`` follows it."""
        self._future = self.stack.submit(fn, *args)

    def poll_work(self) -> tuple[Status, Any]:
        """Where the worker job stands, without waiting: (RUNNING, None) while it runs, (SUCCESS, its return
        value) once done, (FAILURE, None) once it raised, with the reason recorded as by ``fail``.

        A library error keeps its reason code; anything else (a bug) becomes ``internal_error``, reported in
        one line on stderr and in the result, so the cycle fails and reports instead of the executive dying
        with the arm in motion.
        """
        if self._future is None or not self._future.done():
            return Status.RUNNING, None
        future, self._future = self._future, None
        try:
            return Status.SUCCESS, future.result()
        except (PerceptionError, PlanningError, HardwareError) as exc:
            return self.fail(exc.reason, str(exc)), None
        except Exception as exc:
            line = f"{self.label}: {bug_line(exc)}"
            print(f"executive: internal error in {line}", file=sys.stderr)
            return self.fail(CycleReason.INTERNAL_ERROR, line), None

    def drop_work(self) -> None:
        """Forget a job on pre-emption (a running job cannot be interrupted; its result is discarded)."""
        if self._future is not None:
            self._future.cancel()
            self._future = None

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID:
            self.drop_work()

    # -- stage events -------------------------------------------------------------------------
    def tick(self):
        if self.status != Status.RUNNING:
            self.reason = self.message = ""
            self._report = {}
            self._begin_stage()
        yield from super().tick()

    def stop(self, new_status: Status = Status.INVALID) -> None:
        super().stop(new_status)
        if self._t0_wall is not None:
            self._end_stage(new_status)

    def _instruction_id(self) -> int | None:
        current = self.stack.instructions.current if self.stack is not None else None
        return current.id if current is not None else None

    def _begin_stage(self) -> None:
        if self.STAGE is None or self.stack is None:
            return
        self._t0_wall = time.perf_counter()
        self._t0_robot = self.stack.robot.now()
        self.stack.events.emit("stage", id=self._instruction_id(), stage=self.label, kind=self.STAGE, status="running")

    def _end_stage(self, status: Status) -> None:
        wall_ms = (time.perf_counter() - self._t0_wall) * 1000.0
        self._t0_wall = None
        fields = {
            "id": self._instruction_id(),
            "stage": self.label,
            "kind": self.STAGE,
            "status": status.value.lower(),
            "duration_ms": round(wall_ms, 3),
            "robot_s": round(self.stack.robot.now() - self._t0_robot, 4),
        }
        if status == Status.FAILURE:
            fields["reason"] = self.reason
            fields["message"] = self.message
        self.stack.events.emit("stage", **fields, **self._report)

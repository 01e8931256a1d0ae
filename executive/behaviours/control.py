"""Control nodes py_trees 2.6 lacks, usable from tree files: RecoveryNode and BoundedRetry.

Both choose by the failure's reason code, read from their ``reason`` input
port: the key the leaves below them write their ``reason`` output to, because the right fix depends on what failed: an unreachable grasp should
move on to the next candidate, not be planned again.
"""
from typing import Any, Iterator

import py_trees
from py_trees.common import Status
from py_trees.ports import PortInformation, PortsMixin

from executive.behaviours.base import NO_REASON, REASON_PORT
from executive.errors import tree_reasons
from hardware.errors import ReasonCode


def reason_list(text: str) -> list[str]:
    """The codes of a ``recover_on`` / ``give_up_on`` attribute (comma- or semicolon-separated)."""
    return [part.strip() for part in text.replace(";", ",").split(",") if part.strip()]


def _reason_set(text: str) -> frozenset[ReasonCode]:
    """The registered codes ``text`` names; ValueError for a code no registry holds (the tree loader says where)."""
    known = tree_reasons()
    unknown = [code for code in reason_list(text) if code not in known]
    if unknown:
        raise ValueError(f"unknown reason code {unknown[0]!r}")
    return frozenset(known[code] for code in reason_list(text))


def _reason_input() -> dict:
    return {REASON_PORT: PortInformation(str, description="the key the leaves below write their failure's reason to")}

class RecoveryNode(PortsMixin, py_trees.composites.Composite):
    """Nav2's recovery pattern: child 1 is the task, child 2 its fix.

    When the task fails (with a reason in ``recover_on``, or any reason if
    that is empty), the fix runs; if the fix succeeds the task runs again, at
    most ``number_of_retries`` times (Nav2's name). The node fails when the fix fails, the retries are
    spent, or the reason is not one the fix addresses.
    """

    INPUT_PORTS = _reason_input()
    OUTPUT_PORTS: dict = {}
    CONFIG_BOUNDS = {"number_of_retries": (0, 20)}  # checked by the tree loader
    REASON_ATTRIBUTES = ("recover_on",)  # lists of reason codes, checked against the registries by the loader

    def __init__(self, name: str, children: list[py_trees.behaviour.Behaviour] | None = None, number_of_retries: int = 3, recover_on: str = "", **kwargs: Any):
        super().__init__(name=name, children=children, **kwargs)
        if len(self.children) != 2:
            raise ValueError(f"RecoveryNode '{name}' needs exactly two children (task, recovery), got {len(self.children)}")
        self.retries = int(number_of_retries)
        self.recover_on = _reason_set(recover_on)
        self.recoveries = 0

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        task, fix = self.children
        if self.status != Status.RUNNING:
            for child in self.children:
                if child.status != Status.INVALID:
                    child.stop(Status.INVALID)
            self.current_child = task
            self.recoveries = 0
            self.initialise()
        while True:
            child = self.current_child
            yield from child.tick()
            if child.status == Status.RUNNING:
                self.status = Status.RUNNING
                yield self
                return
            if child is task:
                if child.status == Status.SUCCESS:
                    break
                reason = self.get_input(REASON_PORT, default=NO_REASON)
                if self.recoveries >= self.retries or (self.recover_on and reason not in self.recover_on):
                    break
                self.current_child = fix
            else:
                if child.status != Status.SUCCESS:
                    break
                self.recoveries += 1
                self.current_child = task
        self.stop(self.current_child.status)
        yield self


class BoundedRetry(PortsMixin, py_trees.decorators.Decorator):
    """Runs its child again after a failure, up to ``attempts`` runs in all, unless the
    failure's reason is in ``give_up_on`` (retrying would fail the same way).

    Each attempt it starts is an ``attempt`` event (instruction id, attempt number), which the result counts.
    """

    INPUT_PORTS = _reason_input()
    OUTPUT_PORTS: dict = {}
    CONFIG_BOUNDS = {"attempts": (1, 20)}  # checked by the tree loader
    REASON_ATTRIBUTES = ("give_up_on",)

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, attempts: int = 3, give_up_on: str = "", **kwargs: Any):
        super().__init__(name=name, child=child, **kwargs)
        self.attempts = int(attempts)
        self.give_up_on = _reason_set(give_up_on)
        self.stack = None
        self.failures = 0

    def setup(self, **kwargs: Any) -> None:
        self.stack = kwargs.get("stack")

    def initialise(self) -> None:
        self.failures = 0
        self._announce_attempt()

    def _announce_attempt(self) -> None:
        current = self.stack.instructions.current if self.stack is not None else None
        if current is not None:
            self.stack.events.emit("attempt", id=current.id, attempt=self.failures + 1)

    def _withdrawn(self) -> bool:
        """The instruction was cancelled or stopped: its attempt failed for that, and is not retried."""
        if self.stack is None or self.stack.instructions.current is None:
            return False
        return self.stack.instructions.cancel_reason(self.stack.instructions.current.id) is not None

    def update(self) -> Status:
        if self.decorated.status != Status.FAILURE:
            return self.decorated.status
        self.failures += 1
        if self.failures >= self.attempts or self.get_input(REASON_PORT, default=NO_REASON) in self.give_up_on or self._withdrawn():
            return Status.FAILURE
        self._announce_attempt()
        return Status.RUNNING

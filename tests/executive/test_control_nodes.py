"""RecoveryNode and BoundedRetry on scripted children: no simulation, no robot, only the reason-code logic."""
from __future__ import annotations

from types import SimpleNamespace

import py_trees
import pytest
from py_trees.common import Access, Status

from executive.behaviours.control import BoundedRetry, RecoveryNode
from executive.errors import CycleReason
from executive.events import EventLog
from executive.instructions import InstructionQueue, Request
from motion.errors import PlanningReason
from perception.errors import PerceptionReason

REASON_KEY = "/reason"


class Scripted(py_trees.behaviour.Behaviour):
    """Each run takes the next outcome: SUCCESS, or a reason code to fail with (written to /reason, as a leaf
    whose reason port the tree wires to {reason})."""

    def __init__(self, name: str, outcomes: list):
        super().__init__(name)
        self.outcomes = list(outcomes)
        self.runs = 0
        self._reason = self.attach_blackboard_client(name=f"{name}/reason")
        self._reason.register_key(key=REASON_KEY, access=Access.WRITE)

    def update(self) -> Status:
        outcome = self.outcomes[min(self.runs, len(self.outcomes) - 1)]
        self.runs += 1
        if outcome is Status.SUCCESS:
            return Status.SUCCESS
        self._reason.set(REASON_KEY, outcome)
        return Status.FAILURE


def wired(node):
    """The node reading its reason port from REASON_KEY, as reason="{reason}" in a tree file does."""
    node.setup_ports({"reason": REASON_KEY})
    return node


@pytest.fixture(autouse=True)
def clean_blackboard():
    py_trees.blackboard.Blackboard.clear()
    yield
    py_trees.blackboard.Blackboard.clear()


def run(node) -> Status:
    for _ in range(50):
        node.tick_once()
        if node.status != Status.RUNNING:
            return node.status
    raise AssertionError("still running after 50 ticks")


def test_recovery_runs_the_fix_for_a_listed_reason_then_the_task_again():
    task = Scripted("task", [PlanningReason.UNREACHABLE, PlanningReason.UNREACHABLE, Status.SUCCESS])
    fix = Scripted("fix", [Status.SUCCESS])
    node = wired(RecoveryNode("r", [task, fix], number_of_retries=3, recover_on="unreachable,no_convergence"))
    assert run(node) == Status.SUCCESS
    assert (task.runs, fix.runs) == (3, 2)


def test_recovery_gives_up_on_an_unlisted_reason_a_failed_fix_or_spent_retries():
    unlisted = Scripted("task", [PerceptionReason.NO_DEPTH])
    node = wired(RecoveryNode("r", [unlisted, Scripted("fix", [Status.SUCCESS])], number_of_retries=3, recover_on="unreachable"))
    assert run(node) == Status.FAILURE and unlisted.runs == 1

    failing_fix = Scripted("fix", [CycleReason.CANDIDATES_EXHAUSTED])
    node = wired(RecoveryNode("r", [Scripted("task", [PlanningReason.UNREACHABLE]), failing_fix], recover_on="unreachable"))
    assert run(node) == Status.FAILURE and failing_fix.runs == 1

    stubborn = Scripted("task", [PlanningReason.UNREACHABLE])
    node = wired(RecoveryNode("r", [stubborn, Scripted("fix", [Status.SUCCESS])], number_of_retries=2, recover_on="unreachable"))
    assert run(node) == Status.FAILURE and stubborn.runs == 3


def test_an_unknown_reason_code_is_refused_when_the_node_is_built():
    with pytest.raises(ValueError, match="unknown reason code 'unreachble'"):
        RecoveryNode("r", [Scripted("a", [Status.SUCCESS]), Scripted("b", [Status.SUCCESS])], recover_on="unreachble")


def stack_with_instruction():
    queue = InstructionQueue()
    queue.accept(Request("click", u=1, v=2), "stdin")
    queue.take_next()
    events = EventLog()
    seen: list[dict] = []
    events.listeners.append(seen.append)
    return SimpleNamespace(instructions=queue, events=events), seen


def test_bounded_retry_announces_each_attempt_and_stops_on_a_give_up_reason():
    stack, seen = stack_with_instruction()
    child = Scripted("attempt", [CycleReason.GRASP_SLIPPED, PerceptionReason.TARGET_NOT_FOUND, Status.SUCCESS])
    node = wired(BoundedRetry("retry", child, attempts=3, give_up_on="target_not_found"))
    node.setup(stack=stack)
    assert run(node) == Status.FAILURE
    assert [e["attempt"] for e in seen if e["event"] == "attempt"] == [1, 2]


def test_bounded_retry_succeeds_within_its_attempts_and_fails_after_them():
    stack, seen = stack_with_instruction()
    node = wired(BoundedRetry("retry", Scripted("attempt", [CycleReason.EMPTY_GRASP, Status.SUCCESS]), attempts=3))
    node.setup(stack=stack)
    assert run(node) == Status.SUCCESS

    stack, seen = stack_with_instruction()
    node = wired(BoundedRetry("retry", Scripted("attempt", [CycleReason.EMPTY_GRASP]), attempts=2))
    node.setup(stack=stack)
    assert run(node) == Status.FAILURE
    assert [e["attempt"] for e in seen if e["event"] == "attempt"] == [1, 2]


def test_a_withdrawn_instruction_is_not_retried():
    stack, seen = stack_with_instruction()
    child = Scripted("attempt", [CycleReason.EMPTY_GRASP, Status.SUCCESS])
    node = wired(BoundedRetry("retry", child, attempts=3))
    node.setup(stack=stack)
    stack.instructions.cancel_current(CycleReason.STOPPED)
    assert run(node) == Status.FAILURE and child.runs == 1
    assert [e["attempt"] for e in seen if e["event"] == "attempt"] == [1]

"""BehaviorTree.CPP v4's standard control nodes, as tree files write them, on py_trees' composites and decorators.

A tree file written for BehaviorTree.CPP or Nav2 uses these names and
attributes; each class maps one of them onto the py_trees node with the
same semantics (py_trees' own spellings, like ``memory="true"`` or
``Retry num_failures``, are refused by the loader with a hint to these):

===========================  ===============================================
BehaviorTree.CPP v4          py_trees
===========================  ===============================================
Sequence                     Sequence(memory=True): resumes at the running child
ReactiveSequence             Sequence(memory=False): re-checks from the first
Fallback                     Selector(memory=True)
ReactiveFallback             Selector(memory=False)
Parallel success_count=      Parallel: SuccessOnOne (1) or SuccessOnAll (-1 or
  failure_count=               every child); fails on the first failure (1)
RetryUntilSuccessful         Retry(num_failures=num_attempts)
  num_attempts=
Repeat num_cycles=           Repeat(num_success=num_cycles)
Timeout msec=                Timeout(duration=msec / 1000)
Inverter                     Inverter
ForceSuccess / ForceFailure  FailureIsSuccess / SuccessIsFailure
KeepRunningUntilFailure      SuccessIsRunning
AlwaysSuccess / AlwaysFailure  behaviours.Success / behaviours.Failure
===========================  ===============================================

They are not printed in the TreeNodesModel: Groot2 and BehaviorTree.CPP
know them already.
"""
from __future__ import annotations

from typing import Any

import py_trees
from py_trees.ports import PortsMixin


class _Standard(PortsMixin, register=False):
    """No ports: a standard node's attributes are its configuration."""

    INPUT_PORTS: dict = {}
    OUTPUT_PORTS: dict = {}


class Sequence(_Standard, py_trees.composites.Sequence, register=False):
    def __init__(self, name: str, children: list | None = None, **kwargs: Any):
        super().__init__(name=name, memory=True, children=children, **kwargs)


class ReactiveSequence(_Standard, py_trees.composites.Sequence, register=False):
    def __init__(self, name: str, children: list | None = None, **kwargs: Any):
        super().__init__(name=name, memory=False, children=children, **kwargs)


class Fallback(_Standard, py_trees.composites.Selector, register=False):
    def __init__(self, name: str, children: list | None = None, **kwargs: Any):
        super().__init__(name=name, memory=True, children=children, **kwargs)


class ReactiveFallback(_Standard, py_trees.composites.Selector, register=False):
    def __init__(self, name: str, children: list | None = None, **kwargs: Any):
        super().__init__(name=name, memory=False, children=children, **kwargs)


class Parallel(_Standard, py_trees.composites.Parallel, register=False):
    """Succeeds once ``success_count`` children succeeded (-1: all of them); fails at the first failure.

    py_trees' Parallel fails as soon as one child fails and knows "one" or "all" for success, so
    ``failure_count`` must be 1 and ``success_count`` 1, -1 or the number of children.
    """

    CONFIG_BOUNDS = {"success_count": (-1, 1000), "failure_count": (0, 1000)}

    def __init__(self, name: str, children: list | None = None, success_count: int = -1, failure_count: int = 1,
                 **kwargs: Any):
        children = children or []
        problem = self.config_problem({"success_count": success_count, "failure_count": failure_count}, len(children))
        if problem:
            raise ValueError(problem)
        every = int(success_count) in (-1, len(children))
        policy = py_trees.common.ParallelPolicy.SuccessOnAll() if every else py_trees.common.ParallelPolicy.SuccessOnOne()
        super().__init__(name=name, policy=policy, children=children, **kwargs)

    @staticmethod
    def config_problem(attributes: dict, children: int) -> str | None:
        """Why these attributes cannot be served by py_trees' Parallel with ``children`` children (None: they can)."""
        success_count, failure_count = int(attributes.get("success_count", -1)), int(attributes.get("failure_count", 1))
        if failure_count != 1:
            return f"failure_count={failure_count}: py_trees' Parallel fails at the first failed child (write 1)"
        if success_count not in (-1, 1, children):
            return (f"success_count={success_count}: py_trees' Parallel succeeds when one child or every child "
                    f"succeeded (write 1, or -1 for all {children})")
        return None


class RetryUntilSuccessful(_Standard, py_trees.decorators.Retry, register=False):
    CONFIG_BOUNDS = {"num_attempts": (1, 100)}

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, num_attempts: int, **kwargs: Any):
        super().__init__(name=name, child=child, num_failures=int(num_attempts), **kwargs)


class Repeat(_Standard, py_trees.decorators.Repeat, register=False):
    CONFIG_BOUNDS = {"num_cycles": (-1, 10_000)}

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, num_cycles: int, **kwargs: Any):
        super().__init__(name=name, child=child, num_success=int(num_cycles), **kwargs)


class Timeout(_Standard, py_trees.decorators.Timeout, register=False):
    CONFIG_BOUNDS = {"msec": (0, 86_400_000)}

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, msec: int, **kwargs: Any):
        super().__init__(name=name, child=child, duration=int(msec) / 1000.0, **kwargs)


class Inverter(_Standard, py_trees.decorators.Inverter, register=False):
    pass


class ForceSuccess(_Standard, py_trees.decorators.FailureIsSuccess, register=False):
    pass


class ForceFailure(_Standard, py_trees.decorators.SuccessIsFailure, register=False):
    pass


class KeepRunningUntilFailure(_Standard, py_trees.decorators.SuccessIsRunning, register=False):
    pass


class AlwaysSuccess(_Standard, py_trees.behaviours.Success, register=False):
    pass


class AlwaysFailure(_Standard, py_trees.behaviours.Failure, register=False):
    pass


STANDARD_NODES = {cls.__name__: cls for cls in (
    Sequence, ReactiveSequence, Fallback, ReactiveFallback, Parallel, RetryUntilSuccessful, Repeat, Timeout,
    Inverter, ForceSuccess, ForceFailure, KeepRunningUntilFailure, AlwaysSuccess, AlwaysFailure)}

# py_trees' own spellings, which BehaviorTree.CPP refuses, and what to write instead.
OLD_SPELLINGS = {
    "Selector": "Fallback",
    "Retry": 'RetryUntilSuccessful num_attempts="N"',
    "SuccessIsFailure": "ForceFailure",
    "FailureIsSuccess": "ForceSuccess",
    "SuccessIsRunning": "KeepRunningUntilFailure",
}
OLD_ATTRIBUTES = {
    ("Sequence", "memory"): 'BehaviorTree.CPP has no memory attribute: Sequence resumes at the running child '
                            '(memory="true"), ReactiveSequence re-checks from the first (memory="false")',
    ("Fallback", "memory"): 'BehaviorTree.CPP has no memory attribute: Fallback resumes at the running child '
                            '(memory="true"), ReactiveFallback re-checks from the first (memory="false")',
    ("Parallel", "policy"): 'BehaviorTree.CPP writes success_count="1" failure_count="1" (policy success_on_one) '
                            'or success_count="-1" failure_count="1" (success_on_all)',
    ("RetryUntilSuccessful", "num_failures"): 'BehaviorTree.CPP writes num_attempts="N"',
    ("Repeat", "num_success"): 'BehaviorTree.CPP writes num_cycles="N"',
    ("Timeout", "duration"): 'BehaviorTree.CPP writes msec="milliseconds"',
}

"""The shipped tree files load in the real BehaviorTree.CPP v4 parser (behaviortreepy bundles it).

behaviortreepy 0.1.4 registers custom nodes without ports and has no way to
register a custom control node. So each tree goes to BT.CPP as a copy in which
the project's own nodes keep their names but lose their port attributes, and
Nav2's RecoveryNode (a control node with a task and its fix) is written as a
Fallback. Everything of BT.CPP's own vocabulary is checked as the file writes
it: Sequence, Fallback, Parallel success_count / failure_count,
RetryUntilSuccessful num_attempts, ForceFailure, SubTree with its remapped
keys, main_tree_to_execute, the TreeNodesModel. The project's ports are checked
by our own loader against the same TreeNodesModel (test_tree_loading).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import behaviortreepy as bt  # in the test extra
import pytest

from executive.behaviours import REGISTRY
from executive.behaviours.control import RecoveryNode

TREES = sorted((Path(__file__).resolve().parents[2] / "trees").glob("*.xml"))


def factory_with_project_nodes():
    import py_trees

    factory = bt.BehaviorTreeFactory()
    for tag, cls in REGISTRY.items():
        if issubclass(cls, py_trees.decorators.Decorator):
            factory.register_simple_decorator(tag, lambda status, node: status)
        elif not issubclass(cls, py_trees.composites.Composite):
            factory.register_simple_action(tag, lambda node: bt.NodeStatus.SUCCESS)
    return factory


def for_btcpp(text: str) -> str:
    """The tree with the project's nodes' port attributes removed and RecoveryNode written as Fallback."""
    root = ET.fromstring(text)
    for element in root.iter():
        if element.tag in REGISTRY:
            element.attrib = {k: v for k, v in element.attrib.items() if k == "name"}
            if REGISTRY[element.tag] is RecoveryNode:
                element.tag = "Fallback"
    model = root.find("TreeNodesModel")
    if model is not None:  # its RecoveryNode entry would re-declare a node BT.CPP builds in
        for entry in [e for e in model if e.get("ID") == "RecoveryNode"]:
            model.remove(entry)
    return ET.tostring(root, encoding="unicode")


@pytest.mark.parametrize("path", TREES, ids=[p.name for p in TREES])
def test_every_tree_file_loads_in_behaviortree_cpp(path):
    text = path.read_text()
    tree = factory_with_project_nodes().create_tree_from_text(for_btcpp(text))
    assert tree.root_node().name() == "Cycle"  # main_tree_to_execute was found and built
    assert tree.tick_while_running() == bt.NodeStatus.SUCCESS  # every leaf succeeding: BT.CPP runs the cycle through


@pytest.mark.parametrize("old, new, says", [
    ('<Sequence name="Cycle">', '<Sequence name="Cycle" memory="true">', r"port with name \[memory\]"),
    ('success_count="1" failure_count="1"', 'policy="success_on_one"', r"port with name \[policy\]"),
    ('<RetryUntilSuccessful name="RePerceive" num_attempts="3">', '<Retry name="RePerceive" num_failures="3">',
     "Node not recognized: Retry"),
])
def test_py_trees_spellings_are_what_behaviortree_cpp_refuses(old, new, says):
    """The check has teeth: the spellings the trees used before are refused by BT.CPP itself."""
    text = TREES[0].read_text()
    assert old in text
    broken = for_btcpp(text.replace(old, new).replace("</RetryUntilSuccessful>", "</Retry>" if "Retry " in new else "</RetryUntilSuccessful>"))
    with pytest.raises(RuntimeError, match=says):
        factory_with_project_nodes().create_tree_from_text(broken)

"""Tree files: the shipped trees load; broken ones are rejected before anything runs, naming file and line."""
from __future__ import annotations

from pathlib import Path

import py_trees
import pytest

from executive.cli import main
from executive.errors import UserError
from executive.tree_loading import TREE_FILE, load_tree

TREES = Path(__file__).resolve().parents[2] / "trees"

GOOD_LEAF = '<Perceive name="Perceive" frame="{frame}" maps="{maps}"/>'


def tree_text(body: str, extra: str = "") -> str:
    return f"""<?xml version="1.0"?>
<root BTCPP_format="4" main_tree_to_execute="Main">
  <BehaviorTree ID="Main">
    <Sequence name="Main">
      {body}
    </Sequence>
  </BehaviorTree>{extra}
</root>
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "tree.xml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("name", ["grasp_cycle.xml", "grasp_cycle_no_correction.xml"])
def test_shipped_trees_load(name):
    tree = load_tree(TREES / name)
    names = [node.name.rsplit(".", 1)[-1] for node in tree.root.iterate()]
    assert {"AwaitInstruction", "Perceive", "SelectTarget", "Plan", "Pick", "GraspVerify", "Carry", "StillHeld", "Place"} <= set(names)
    assert ("CorrectPose" in names) == (name == "grasp_cycle.xml")


def test_default_tree_is_found_without_arguments():
    assert TREE_FILE == TREES / "grasp_cycle.xml"
    assert isinstance(load_tree().root, py_trees.composites.Sequence)


@pytest.mark.parametrize(
    "body, line, words",
    [
        # line 5 is the body's line in tree_text
        ('<Percieve name="P" frame="{frame}" maps="{maps}"/>', 5, ["unknown node type 'Percieve'", "did you mean Perceive"]),
        ('<Perceive name="P" frame="{frame}" mapz="{maps}"/>', 5, ["unknown port 'mapz'", "did you mean maps"]),
        ('<Execute name="E" phase="pick"/>', 5, ["missing required input port 'plan'"]),
        ('<SelectTarget name="S" instruction="{i}" frame="{f}" maps="{m}" k="five"/>', 5, ["'k' expects int", "'five'"]),
        ('<Perceive name="P" frame="frame" maps="{maps}"/>', 5, ["output port 'frame' must name a blackboard key"]),
        ('<SubTree ID="Atempt"/>', 5, ["missing subtree 'Atempt'", "defined: Main"]),
        ('<RetryUntilSuccessful name="R" num_attempts="x">' + GOOD_LEAF + "</RetryUntilSuccessful>", 5,
         ["'num_attempts' expects int"]),
        ('<RetryUntilSuccessful name="R">' + GOOD_LEAF + "</RetryUntilSuccessful>", 5,
         ["missing required attribute 'num_attempts'"]),
        ('<BoundedRetry name="B" attempts="3" reason="{reason}"/>', 5, ["exactly one child"]),
        ('<Parallel name="P" success_count="2">' + GOOD_LEAF + GOOD_LEAF + GOOD_LEAF + "</Parallel>", 5,
         ["success_count=2: py_trees' Parallel succeeds when one child or every child succeeded"]),
        ('<Parallel name="P" failure_count="2">' + GOOD_LEAF + "</Parallel>", 5, ["failure_count=2"]),
        # py_trees' own spellings point to BehaviorTree.CPP's
        ('<Sequence name="S" memory="true">' + GOOD_LEAF + "</Sequence>", 5, ["'memory' is py_trees' dialect", "ReactiveSequence"]),
        ('<Fallback name="F" memory="false">' + GOOD_LEAF + "</Fallback>", 5, ["ReactiveFallback re-checks from the first"]),
        ('<Parallel name="P" policy="success_on_one">' + GOOD_LEAF + "</Parallel>", 5, ['success_count="1" failure_count="1"']),
        ('<Retry name="R" num_failures="3">' + GOOD_LEAF + "</Retry>", 5, ["Retry is py_trees' spelling", 'RetryUntilSuccessful num_attempts="N"']),
        ('<SuccessIsFailure name="S">' + GOOD_LEAF + "</SuccessIsFailure>", 5, ["BehaviorTree.CPP v4 writes ForceFailure"]),
        ('<Selector name="S">' + GOOD_LEAF + "</Selector>", 5, ["BehaviorTree.CPP v4 writes Fallback"]),
        ('<OneShot name="O">' + GOOD_LEAF + "</OneShot>", 5, ["OneShot is a py_trees decorator that BehaviorTree.CPP v4 does not have"]),
        ('<sequence name="S">' + GOOD_LEAF + "</sequence>", 5, ["case-sensitive: did you mean Sequence?"]),
        ('<RecoveryNode name="R" retries="2" reason="{r}">' + GOOD_LEAF + GOOD_LEAF + "</RecoveryNode>", 5,
         ["unknown port 'retries'", "number_of_retries"]),
        ("<Perceive name='P' frame='{frame}' maps='{maps}'>", 6, ["XML syntax error", "mismatched tag"]),  # unclosed: </Sequence> on line 6
    ],
)
def test_broken_tree_rejected_with_file_and_line(tmp_path, body, line, words):
    path = write(tmp_path, tree_text(body))
    with pytest.raises(UserError) as caught:
        load_tree(path)
    message = str(caught.value)
    assert message.startswith(f"{path}:{line}:"), message
    for word in words:
        assert word in message
    assert "\n" not in message


def test_an_input_nobody_writes_is_rejected_with_its_line(tmp_path):
    text = (TREES / "grasp_cycle.xml").read_text().replace('<Plan name="Plan" grasp_pose="{grasp_pose}"', '<Plan name="Plan" grasp_pose="{grasp_poze}"')
    line = next(i for i, l in enumerate(text.splitlines(), 1) if "{grasp_poze}" in l)
    path = write(tmp_path, text)
    with pytest.raises(UserError, match=rf"^{path}:{line}: Plan 'Plan': input port 'grasp_pose' reads /Attempt/grasp_poze, which no node writes"):
        load_tree(path)


@pytest.mark.parametrize("where, old, new", [
    ("a leaf", '<Plan name="Plan" grasp_pose="{grasp_pose}" plan="{plan}" reason="{reason}"/>',
     '<Plan name="Plan" grasp_pose="{grasp_pose}" plan="{plan}"/>'),
    ("a subtree", 'mask="{mask}" reason="{reason}"/>', 'mask="{mask}"/>'),
])
def test_a_failure_reason_its_recovery_node_would_not_see_is_rejected(tmp_path, where, old, new):
    text = (TREES / "grasp_cycle.xml").read_text()
    assert old in text
    path = write(tmp_path, text.replace(old, new))
    expected = ("Plan 'Plan': its failures' reason is not seen by RecoveryNode 'PlanOrNextCandidate'" if where == "a leaf"
                else "OpenGripper 'OpenGripper': its failures' reason is not seen by BoundedRetry 'Attempts'")
    with pytest.raises(UserError, match=rf"^{path}:\d+: {expected} above it: wire both to one key"):
        load_tree(path)


def test_error_in_an_included_file_names_that_file(tmp_path):
    included = tmp_path / "attempt.xml"
    included.write_text(
        '<root BTCPP_format="4">\n  <BehaviorTree ID="Attempt">\n    <Sequence name="A">\n'
        '      <Plan name="Plan" grasp_pose="{pose}" plan="{plan}" speed="fast"/>\n    </Sequence>\n  </BehaviorTree>\n</root>\n'
    )
    path = write(tmp_path, tree_text('<SubTree ID="Attempt" name="Attempt"/>').replace(
        '<root BTCPP_format="4" main_tree_to_execute="Main">',
        '<root BTCPP_format="4" main_tree_to_execute="Main">\n  <Include file="attempt.xml"/>'))
    with pytest.raises(UserError, match=rf"^{included}:4: Plan: unknown port 'speed'"):
        load_tree(path)


def test_valid_include_and_subtree_remapping_load(tmp_path):
    included = tmp_path / "attempt.xml"
    included.write_text(
        '<root BTCPP_format="4">\n  <BehaviorTree ID="Attempt">\n'
        '    <Perceive name="Perceive" frame="{frame}" maps="{maps}"/>\n  </BehaviorTree>\n</root>\n'
    )
    path = write(tmp_path, tree_text('<SubTree ID="Attempt" name="Attempt" frame="{frame}"/>').replace(
        'main_tree_to_execute="Main">', 'main_tree_to_execute="Main">\n  <Include file="attempt.xml"/>'))
    tree = load_tree(path)
    (perceive,) = [n for n in tree.root.iterate() if n.name.endswith("Perceive")]
    assert perceive._get_blackboard_key("frame") == "/frame"  # remapped through the SubTree tag
    assert perceive._get_blackboard_key("maps") == "/Attempt/maps"  # scoped to the subtree instance


def test_cli_show_rejects_a_broken_tree_with_exit_code_2(tmp_path, capsys):
    path = write(tmp_path, tree_text('<Percieve name="P"/>'))
    assert main(["show", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{path}:5: unknown node type 'Percieve'" in err[0]


def test_cli_run_rejects_a_broken_tree_before_building_anything(tmp_path, capsys):
    path = write(tmp_path, tree_text('<Execute name="E" phase="pick"/>'))
    assert main(["run", str(path)]) == 2
    assert f"{path}:5: Execute: missing required input port 'plan'" in capsys.readouterr().err


def test_cli_show_prints_the_tree_and_writes_dot(tmp_path, capsys):
    dot = tmp_path / "tree.dot"
    assert main(["show", str(TREES / "grasp_cycle.xml"), "--dot", str(dot)]) == 0
    out = capsys.readouterr().out
    assert "--> Perceive" in out and "/_/ CancelGuard" in out
    assert dot.read_text().startswith("digraph")


@pytest.mark.parametrize("name", ["grasp_cycle.xml", "grasp_cycle_no_correction.xml"])
def test_embedded_groot2_nodes_model_matches_the_registry(name):
    from executive.behaviours import REGISTRY
    from executive.tree_loading import nodes_model_xml

    text = (TREES / name).read_text()
    embedded = text[text.index("<TreeNodesModel>"): text.index("</TreeNodesModel>") + len("</TreeNodesModel>")]
    model = nodes_model_xml(REGISTRY, TREES / name)
    assert [line.strip() for line in embedded.splitlines()] == [line.strip() for line in model.splitlines()]
    # The Attempt subtree's model: what it reads, what it writes back out.
    attempt = model[model.index('<SubTree ID="Attempt">'):]
    assert '<input_port name="instruction"/>' in attempt and '<inout_port name="failed_grasps"/>' in attempt
    assert '<output_port name="frame"/>' in attempt and '<inout_port name="reason"/>' in attempt

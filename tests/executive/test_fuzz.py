"""Property-based fuzzing (Hypothesis, seeded, a bounded number of cases) of what users feed the executive:
instruction lines, tree files and scene files. Whatever the input, the answer is one ack or one clean,
one-line error; never another exception.

The number of cases per target is FUZZ_CASES (the closing figures of the reliability issue quote it).
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from executive.errors import UserError
from executive.instructions import MAX_ID, InstructionError, Request, parse_line
from hardware.errors import SceneError

FUZZ_CASES = 1000
SETTINGS = settings(max_examples=FUZZ_CASES, derandomize=True, deadline=None, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
REASONS = {"malformed", "line_too_long", "outside_image", "unknown_category", "out_of_range"}
SIZE = (320, 240)
CATEGORIES = ("banana", "lemon", "box")
REPO = Path(__file__).resolve().parents[2]
DEFAULT_TREE = (REPO / "trees" / "grasp_cycle.xml").read_text()

# -- instruction lines --------------------------------------------------------------------------------
OPS = ["click", "grasp", "cancel", "stop", "status", "subscribe", "quit", "auth", "CLICK", "dance", ""]
numbers = st.one_of(
    st.integers(-10**30, 10**30), st.integers(-5, 400), st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(["1e400", "-0", "0x10", "1_000", "NaN", "inf", "1" + "0" * 500, "３"]),
)
words = st.one_of(numbers.map(str), st.sampled_from(CATEGORIES + ("unicorn", "Banana")), st.text(max_size=12))
text_lines = st.builds(lambda op, args: " ".join([op, *args]), st.sampled_from(OPS), st.lists(words, max_size=4))
json_values = st.recursive(
    st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=12)),
    lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=12,
)
json_lines = st.builds(
    lambda op, fields: json.dumps({"op": op, **fields}) if op is not None else json.dumps(fields),
    st.one_of(st.none(), st.sampled_from(OPS), json_values),
    st.dictionaries(st.sampled_from(["u", "v", "id", "category", "token", "x"]), json_values, max_size=4),
)
nested = st.builds(lambda depth, opener: '{"op": "click", "u": ' + opener * depth, st.integers(1, 1100),
                   st.sampled_from(["[", "{\"a\":", "[{\"b\":"]))
lines = st.one_of(text_lines, json_lines, nested, st.text(max_size=1100), st.binary(max_size=1100))


def _one_line(message: str) -> bool:
    return bool(message) and "\n" not in message and len(message) <= 300


@SETTINGS
@given(lines)
def test_the_parser_gives_a_request_or_one_clean_rejection(line):
    try:
        request = parse_line(line, SIZE, CATEGORIES)
    except InstructionError as exc:
        assert exc.reason in REASONS and _one_line(str(exc)), (exc.reason, str(exc))
        return
    assert isinstance(request, Request)
    if request.op == "click":
        assert 0 <= request.u < SIZE[0] and 0 <= request.v < SIZE[1]
    if request.op == "grasp":
        assert request.category in CATEGORIES
    if request.target_id is not None:
        assert 1 <= request.target_id <= MAX_ID


def test_the_runner_answers_every_line_with_exactly_one_ack(make_harness):
    """Through the runner itself (queue, cancel, stop, quit): one ack per non-blank line, none of them an internal error."""
    h = make_harness()
    runner, queue = h.runner, h.stack.instructions

    @SETTINGS
    @given(st.lists(lines, min_size=1, max_size=6))
    def check(batch):
        before = len(h.of("ack"))
        runner.submit_lines(batch, "stdin")
        runner.handle_inbox()
        acks = h.of("ack")[before:]
        expected = sum(bool((b.decode("utf-8", "replace") if isinstance(b, bytes) else b).strip()) for b in batch)
        assert len(acks) == expected, (batch, acks)
        assert not [a for a in acks if a.get("reason") == "internal_error"], acks
        queue.drop_pending()  # nothing is meant to run: start each case from an idle executive
        queue.current = None
        runner.quitting = False

    check()


def fuzz_file_loader(path: Path, files, load, error: type[Exception], valid) -> dict:
    """Write each generated file to ``path`` and load it: ``valid(result)`` or one line of ``error`` naming the file."""
    outcomes = {"loaded": 0, "refused": 0}

    @SETTINGS
    @given(files)
    def check(data):
        path.write_bytes(data)
        try:
            result = load(path)
        except error as exc:
            assert str(exc).startswith(str(path)) and _one_line(str(exc)), str(exc)
            outcomes["refused"] += 1
            return
        assert valid(result)
        outcomes["loaded"] += 1

    check()
    return outcomes


# -- tree files ---------------------------------------------------------------------------------------
ATTRIBUTE = re.compile(r'(\w+)="([^"]*)"')
values = st.one_of(st.sampled_from(["nan", "inf", "-1", "0", "1e9", "1000000000", "{", "{}", "{frame}", "{@x}", "",
                                    "true", "maybe", "unreachable,nonsense", "3.0.1", "&amp;", "&#0;"]),
                   st.text(alphabet=st.characters(blacklist_characters='"<&', blacklist_categories=("Cs",)), max_size=10))
tags = st.sampled_from(["Sequence", "Fallback", "Parallel", "Retry", "RetryUntilSuccessful", "Timeout", "SubTree",
                        "ReactiveSequence", "ForceFailure", "Selector", "Perceive", "Bogus",
                        "Inverter", "RecoveryNode", "BoundedRetry", "root", "BehaviorTree"])


NEST_AROUND = '<GoHome name="ClearView" reason="{reason}"/>'
assert NEST_AROUND in DEFAULT_TREE, "the nesting mutation needs this element of the default tree"


@st.composite
def mutated_trees(draw) -> bytes:
    text = DEFAULT_TREE
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["value", "delete_line", "duplicate_line", "tag", "truncate", "insert", "nest"]))
        if kind == "value":
            spots = list(ATTRIBUTE.finditer(text))
            if spots:
                spot = spots[draw(st.integers(0, len(spots) - 1))]
                text = text[:spot.start(2)] + draw(values) + text[spot.end(2):]
        elif kind in ("delete_line", "duplicate_line"):
            rows = text.split("\n")
            i = draw(st.integers(0, len(rows) - 1))
            rows[i:i + 1] = [] if kind == "delete_line" else [rows[i], rows[i]]
            text = "\n".join(rows)
        elif kind == "tag":
            names = list(re.finditer(r"<(/?)(\w+)", text))
            if names:
                spot = names[draw(st.integers(0, len(names) - 1))]
                text = text[:spot.start(2)] + draw(tags) + text[spot.end(2):]
        elif kind == "truncate":
            text = text[: draw(st.integers(0, len(text)))]
        elif kind == "insert":
            at = draw(st.integers(0, len(text)))
            text = text[:at] + draw(st.text(max_size=20)) + text[at:]
        else:  # deep or wide nesting
            depth = draw(st.integers(1, 2000))
            text = text.replace(NEST_AROUND, "<Sequence>" * depth + NEST_AROUND + "</Sequence>" * depth, 1)
    data = text.encode("utf-8", "surrogatepass")
    if draw(st.booleans()) and draw(st.booleans()):
        at = draw(st.integers(0, len(data)))
        data = data[:at] + draw(st.binary(min_size=1, max_size=8)) + data[at:]
    return data


def test_the_tree_loader_builds_a_tree_or_names_the_problem_in_one_line(tmp_path):
    from executive.tree_loading import load_tree

    outcomes = fuzz_file_loader(tmp_path / "fuzzed.xml", mutated_trees(), load_tree, UserError,
                                lambda tree: tree.root is not None)
    assert outcomes["loaded"] and outcomes["refused"]  # the mutations reach both sides of the loader


# -- scene files --------------------------------------------------------------------------------------
scene_values = st.one_of(
    st.none(), st.booleans(), numbers, st.text(max_size=10),
    st.sampled_from(["box", "banana", "shape", "pybullet_data:random_urdfs/001/001.urdf", "missing.urdf", "a\0b"]),
    st.lists(numbers, max_size=5), st.lists(st.floats(-0.6, 0.6), min_size=2, max_size=3),
)
scene_objects = st.dictionaries(
    st.sampled_from(["category", "urdf", "mesh", "position", "orientation", "yaw", "scale", "colour"]), scene_values,
    max_size=6,
)
scenes = st.one_of(
    st.dictionaries(st.sampled_from(["objects", "seed", "name", "description", "seeed"]),
                    st.one_of(scene_values, st.lists(st.one_of(scene_objects, scene_values), max_size=4)), max_size=4),
    st.builds(lambda objects, seed: {"objects": objects, "seed": seed}, st.lists(scene_objects, min_size=1, max_size=3),
              st.one_of(st.integers(-2, 2**33), numbers)),
    json_values,
)


def test_the_scene_loader_gives_a_scene_or_one_clean_error(tmp_path):
    from hardware.sim.scenes import SceneSpec, load_scene_file

    data = st.one_of(scenes.map(lambda d: json.dumps(d).encode()), st.binary(max_size=200),
                     st.integers(1, 200_000).map(lambda n: b'{"objects": ' + b"[" * n))
    outcomes = fuzz_file_loader(tmp_path / "fuzzed.json", data, load_scene_file, SceneError,
                                lambda spec: isinstance(spec, SceneSpec) and bool(spec.objects))
    assert outcomes["refused"]

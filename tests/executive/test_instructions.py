"""Instruction parsing and queueing (no simulation needed)."""
from __future__ import annotations

import pytest

from executive.instructions import MAX_LINE_LENGTH, InstructionError, InstructionQueue, parse_line

SIZE = (320, 240)
CATEGORIES = ("banana", "lemon", "box")


@pytest.mark.parametrize(
    "line, op, fields",
    [
        ("click 12 34", "click", {"u": 12, "v": 34}),
        ("  CLICK 0 239 ", "click", {"u": 0, "v": 239}),
        ('{"op": "click", "u": 312.0, "v": 5}', "click", {"u": 312, "v": 5}),
        ("grasp Banana", "grasp", {"category": "banana"}),
        ('{"op": "grasp", "category": "lemon"}', "grasp", {"category": "lemon"}),
        ("cancel", "cancel", {"target_id": None}),
        ("cancel 7", "cancel", {"target_id": 7}),
        ('{"op": "cancel", "id": 3}', "cancel", {"target_id": 3}),
        ("stop", "stop", {}),
        ("status", "status", {}),
        ('{"op": "quit"}', "quit", {}),
        (b"subscribe\r", "subscribe", {}),
    ],
)
def test_valid_lines(line, op, fields):
    request = parse_line(line, SIZE, CATEGORIES)
    assert request.op == op
    for key, value in fields.items():
        assert getattr(request, key) == value


@pytest.mark.parametrize(
    "line, reason",
    [
        ("click 320 10", "outside_image"),
        ("click -1 10", "outside_image"),
        ('{"op": "click", "u": 5, "v": 240}', "outside_image"),
        ("grasp unicorn", "unknown_category"),
        ("click 1", "malformed"),
        ("click 1.5 2", "malformed"),
        ("grasp", "malformed"),
        ("status now", "malformed"),
        ("dance", "malformed"),
        ("{not json", "malformed"),
        ('{"u": 1}', "malformed"),
        ('{"op": "click", "u": true, "v": 2}', "malformed"),
        (b"click \xff 2", "malformed"),
        ("grasp " + "a" * MAX_LINE_LENGTH, "line_too_long"),
        (b"x" * (MAX_LINE_LENGTH + 1), "line_too_long"),
    ],
)
def test_rejected_lines_carry_a_reason(line, reason):
    with pytest.raises(InstructionError) as caught:
        parse_line(line, SIZE, CATEGORIES)
    assert caught.value.reason == reason
    assert str(caught.value) and "\n" not in str(caught.value)


def test_unknown_category_message_lists_the_known_ones():
    with pytest.raises(InstructionError, match="known categories: banana, lemon, box"):
        parse_line("grasp kiwi", SIZE, CATEGORIES)


def test_queue_runs_in_arrival_order_and_cancels():
    queue = InstructionQueue()
    first = queue.accept(parse_line("click 1 2", SIZE, CATEGORIES), "stdin")
    second = queue.accept(parse_line("grasp box", SIZE, CATEGORIES), "tcp-1")
    third = queue.accept(parse_line("grasp lemon", SIZE, CATEGORIES), "stdin")
    assert (first.id, second.id, third.id) == (1, 2, 3)
    assert queue.take_next() is first
    assert queue.take_next() is first  # one cycle at a time
    assert queue.remove_pending(third.id) is third
    assert queue.cancel_current() is first and queue.cancel_reason(first.id) == "cancelled"
    queue.finish(first.id)
    assert queue.cancel_reason(first.id) is None
    assert queue.take_next() is second
    queue.finish(second.id)
    assert queue.idle

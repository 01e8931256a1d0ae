"""Instructions: parsing one line of text or JSON, and the queue the tree takes them from.

Grammar (one instruction per line, text or JSON with the same meaning):

    click U V            {"op": "click", "u": 312, "v": 240}
    grasp CATEGORY       {"op": "grasp", "category": "banana"}
    cancel [ID]          {"op": "cancel"} / {"op": "cancel", "id": 3}
    stop                 {"op": "stop"}
    status               {"op": "status"}
    subscribe            {"op": "subscribe"}      (TCP clients, console pages: receive every event)
    quit                 {"op": "quit"}

Every instruction gets exactly one acknowledgement (accepted with an id, or
rejected with a reason code); every accepted ``click`` / ``grasp`` gets
exactly one result. Grasp instructions that arrive while a cycle runs are
queued and run in arrival order, one cycle each. ``cancel`` pre-empts the
running cycle (or, when none runs, withdraws the next queued one; ``cancel ID``
names the instruction, running or queued); ``stop`` halts the
arm at once, cancels the running cycle and every queued one; ``quit`` (or end
of input) lets the running and queued cycles finish, then the executive exits.
Blank lines are not instructions and get no acknowledgement.
"""
from __future__ import annotations

import json
import math
from collections import deque
from dataclasses import dataclass, field

from executive.errors import CycleReason, Rejection
from hardware.errors import CodedError

MAX_LINE_LENGTH = 1024  # bytes; a longer line is rejected as over-long
# An instruction is one flat JSON object; deeper nesting is refused before decoding, so no line can
# exhaust the decoder's recursion.
MAX_JSON_DEPTH = 2
MAX_NUMBER_DIGITS = 12  # no pixel or id needs more; a longer literal is refused before conversion
MAX_ID = 2**31 - 1

GRASP_OPS = ("click", "grasp")
CONTROL_OPS = ("cancel", "stop", "status", "subscribe", "quit")
# The JSON fields each op may carry besides "op"; any other field is a mistake worth reporting.
FIELDS = {"click": {"u", "v"}, "grasp": {"category"}, "cancel": {"id"}}


class InstructionError(CodedError):
    """A line that is not a valid instruction; ``reason`` is the rejection code."""

    REASONS = Rejection


@dataclass(frozen=True)
class Request:
    """A parsed line: ``op`` plus the arguments it needs (pixels, category or an id to cancel)."""

    op: str
    u: int | None = None
    v: int | None = None
    category: str | None = None
    target_id: int | None = None


@dataclass(frozen=True)
class Instruction:
    """An accepted grasp instruction: a click on pixel (u, v) or a category name."""

    id: int
    op: str
    u: int | None = None
    v: int | None = None
    category: str | None = None
    client: str = "stdin"

    def describe(self) -> dict:
        if self.op == "click":
            return {"op": "click", "u": self.u, "v": self.v}
        return {"op": "grasp", "category": self.category}


def shorten(value, limit: int = 40) -> str:
    """``repr(value)`` cut to ``limit`` characters, so a message about a value stays one short line."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _as_int(value, what: str, low: int, high: int) -> int:
    """An integer from a JSON number or a word of text; ``what`` names it in the message."""
    problem = f"{what} must be an integer, got {shorten(value)}"
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise InstructionError(Rejection.MALFORMED, problem)
    if isinstance(value, str) and len(value.strip().lstrip("+-").lstrip("0")) > MAX_NUMBER_DIGITS:
        raise InstructionError(Rejection.MALFORMED, f"{what}: {shorten(value)} has more than {MAX_NUMBER_DIGITS} digits")
    try:
        number = float(value)
    except (ValueError, OverflowError):
        raise InstructionError(Rejection.MALFORMED, problem) from None
    if not math.isfinite(number) or not number.is_integer():
        raise InstructionError(Rejection.MALFORMED, problem)
    if not low <= number <= high:
        raise InstructionError(Rejection.OUT_OF_RANGE, f"{what} must be in {low}..{high}, got {shorten(value)}")
    return int(number)


def _json_depth(text: str) -> int:
    """How deeply arrays and objects nest in ``text`` (brackets inside strings do not count)."""
    depth = deepest = 0
    in_string = escaped = False
    for char in text:
        if in_string:
            if escaped:
                escaped = False
            elif char == "\\":
                escaped = True
            elif char == '"':
                in_string = False
        elif char == '"':
            in_string = True
        elif char in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif char in "]}":
            depth -= 1
    return deepest


def _json_integer(literal: str) -> int:
    if len(literal.lstrip("-")) > MAX_NUMBER_DIGITS:
        raise InstructionError(Rejection.MALFORMED, f"number {shorten(literal)} has more than {MAX_NUMBER_DIGITS} digits")
    return int(literal)


def _json_constant(name: str):
    raise InstructionError(Rejection.MALFORMED, f"{name} is not a number an instruction can use")


def _from_json(line: str) -> dict:
    if _json_depth(line) > MAX_JSON_DEPTH:
        raise InstructionError(Rejection.MALFORMED, f"JSON nested deeper than {MAX_JSON_DEPTH} levels; an instruction is one flat object")
    try:
        obj = json.loads(line, parse_int=_json_integer, parse_constant=_json_constant)
    except json.JSONDecodeError as exc:
        raise InstructionError(Rejection.MALFORMED, f"not valid JSON ({exc.msg} at column {exc.colno})") from None
    if not isinstance(obj, dict) or not isinstance(obj.get("op"), str):
        raise InstructionError(Rejection.MALFORMED, 'a JSON instruction must be an object with a string "op"')
    unknown = sorted(set(obj) - {"op"} - FIELDS.get(obj["op"].lower(), set()))
    if unknown:
        raise InstructionError(Rejection.MALFORMED, f"{shorten(obj['op'], 20)} takes no field {shorten(unknown[0], 30)}")
    return obj


def _from_text(line: str) -> dict:
    words = line.split()
    op = words[0].lower()
    args = words[1:]
    if op == "click":
        if len(args) != 2:
            raise InstructionError(Rejection.MALFORMED, "usage: click U V (two integer pixel coordinates)")
        return {"op": op, "u": args[0], "v": args[1]}
    if op == "grasp":
        if len(args) != 1:
            raise InstructionError(Rejection.MALFORMED, "usage: grasp CATEGORY (one category name)")
        return {"op": op, "category": args[0]}
    if op == "cancel":
        if len(args) > 1:
            raise InstructionError(Rejection.MALFORMED, "usage: cancel [ID]")
        return {"op": op, "id": args[0]} if args else {"op": op}
    if args:
        raise InstructionError(Rejection.MALFORMED, f"usage: {shorten(op, 20)} (takes no arguments)")
    return {"op": op}


def parse_line(line: str | bytes, image_size: tuple[int, int], categories: tuple[str, ...]) -> Request:
    """Parse one instruction line; raise InstructionError(reason, message) when it is not valid.

    image_size is (width, height) of the camera image; categories the names the detector knows.
    Whatever the line, the outcome is a Request or an InstructionError with a one-line message.
    """
    if isinstance(line, bytes):
        if len(line) > MAX_LINE_LENGTH:
            raise InstructionError(Rejection.LINE_TOO_LONG, f"instruction longer than {MAX_LINE_LENGTH} bytes")
        try:
            line = line.decode("utf-8")
        except UnicodeDecodeError:
            raise InstructionError(Rejection.MALFORMED, "instruction is not UTF-8 text") from None
    if len(line.encode("utf-8", "surrogatepass")) > MAX_LINE_LENGTH:
        raise InstructionError(Rejection.LINE_TOO_LONG, f"instruction longer than {MAX_LINE_LENGTH} bytes")
    line = line.strip()
    if not line:
        raise InstructionError(Rejection.MALFORMED, "empty instruction")
    fields = _from_json(line) if line.startswith("{") else _from_text(line)
    op = fields["op"].lower()
    if op == "click":
        if "u" not in fields or "v" not in fields:
            raise InstructionError(Rejection.MALFORMED, 'a click needs "u" and "v" pixel coordinates')
        width, height = image_size
        try:
            u = _as_int(fields["u"], "u", 0, width - 1)
            v = _as_int(fields["v"], "v", 0, height - 1)
        except InstructionError as exc:
            if exc.reason != Rejection.OUT_OF_RANGE:
                raise
            raise InstructionError(
                Rejection.OUTSIDE_IMAGE, f"pixel ({shorten(fields['u'], 16)}, {shorten(fields['v'], 16)}) is outside the "
                                 f"{width}x{height} camera image"
            ) from None
        return Request("click", u=u, v=v)
    if op == "grasp":
        category = fields.get("category")
        if not isinstance(category, str) or not category:
            raise InstructionError(Rejection.MALFORMED, 'a grasp needs a "category" name')
        category = category.lower()
        if category not in categories:
            raise InstructionError(
                Rejection.UNKNOWN_CATEGORY, f"unknown category {shorten(category)}; known categories: {', '.join(categories)}"
            )
        return Request("grasp", category=category)
    if op == "cancel":
        target = fields.get("id")
        return Request("cancel", target_id=None if target is None else _as_int(target, "id", 1, MAX_ID))
    if op in CONTROL_OPS:
        return Request(op)
    raise InstructionError(
        Rejection.MALFORMED, f"unknown instruction {shorten(op, 30)}; expected one of: {', '.join(GRASP_OPS + CONTROL_OPS)}"
    )


@dataclass
class InstructionQueue:
    """Accepted grasp instructions in arrival order, the one being run, and cancellation flags.

    Owned by the runner's thread: channels hand lines to the runner, which parses
    them and calls these methods; the tree's leaves read from here.
    """

    pending: deque = field(default_factory=deque)
    current: Instruction | None = None
    next_id: int = 1
    cancelled: dict = field(default_factory=dict)  # instruction id -> reason code

    def new_id(self) -> int:
        """The next instruction id (grasp and control instructions share one sequence)."""
        self.next_id += 1
        return self.next_id - 1

    def accept(self, request: Request, client: str) -> Instruction:
        instruction = Instruction(self.new_id(), request.op, request.u, request.v, request.category, client)
        self.pending.append(instruction)
        return instruction

    def take_next(self) -> Instruction | None:
        """Start the oldest pending instruction (None when there is none)."""
        if self.current is None and self.pending:
            self.current = self.pending.popleft()
        return self.current

    def finish(self, instruction_id: int) -> None:
        if self.current is not None and self.current.id == instruction_id:
            self.current = None
        self.cancelled.pop(instruction_id, None)

    def cancel_current(self, reason: CycleReason = CycleReason.CANCELLED) -> Instruction | None:
        if self.current is not None:
            self.cancelled[self.current.id] = reason
        return self.current

    def remove_pending(self, instruction_id: int) -> Instruction | None:
        for instruction in self.pending:
            if instruction.id == instruction_id:
                self.pending.remove(instruction)
                return instruction
        return None

    def drop_pending(self) -> list[Instruction]:
        dropped = list(self.pending)
        self.pending.clear()
        return dropped

    def serves(self, client: str) -> bool:
        """Whether an instruction of ``client`` is running or queued."""
        return any(i.client == client for i in ([self.current] if self.current else []) + list(self.pending))

    def cancel_reason(self, instruction_id: int) -> str | None:
        return self.cancelled.get(instruction_id)

    @property
    def idle(self) -> bool:
        return self.current is None and not self.pending

"""Instructions: parsing one line of text or JSON, and the queue the tree takes them from.

Grammar (one instruction per line, text or JSON with the same meaning):

    click U V            {"op": "click", "u": 312, "v": 240}
    grasp CATEGORY       {"op": "grasp", "category": "banana"}
    cancel [ID]          {"op": "cancel"} / {"op": "cancel", "id": 3}
    stop                 {"op": "stop"}
    status               {"op": "status"}
    subscribe            {"op": "subscribe"}      (TCP clients: receive every event)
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
from collections import deque
from dataclasses import dataclass, field

MAX_LINE_LENGTH = 1024  # bytes; a longer line is rejected as over-long

GRASP_OPS = ("click", "grasp")
CONTROL_OPS = ("cancel", "stop", "status", "subscribe", "quit")


class InstructionError(Exception):
    """A line that is not a valid instruction; ``reason`` is the rejection code."""

    def __init__(self, reason: str, message: str):
        super().__init__(message)
        self.reason = reason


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


def _as_int(value, what: str) -> int:
    if isinstance(value, bool):
        raise InstructionError("malformed", f"{what} must be an integer pixel, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InstructionError("malformed", f"{what} must be an integer pixel, got {value!r}") from None
    if not number.is_integer():
        raise InstructionError("malformed", f"{what} must be an integer pixel, got {value!r}")
    return int(number)


def _from_json(line: str) -> dict:
    try:
        obj = json.loads(line)
    except json.JSONDecodeError as exc:
        raise InstructionError("malformed", f"not valid JSON ({exc.msg} at column {exc.colno})") from None
    if not isinstance(obj, dict) or not isinstance(obj.get("op"), str):
        raise InstructionError("malformed", 'a JSON instruction must be an object with a string "op"')
    return obj


def _from_text(line: str) -> dict:
    words = line.split()
    op = words[0].lower()
    args = words[1:]
    if op == "click":
        if len(args) != 2:
            raise InstructionError("malformed", "usage: click U V (two integer pixel coordinates)")
        return {"op": op, "u": args[0], "v": args[1]}
    if op == "grasp":
        if len(args) != 1:
            raise InstructionError("malformed", "usage: grasp CATEGORY (one category name)")
        return {"op": op, "category": args[0]}
    if op == "cancel":
        if len(args) > 1:
            raise InstructionError("malformed", "usage: cancel [ID]")
        return {"op": op, "id": args[0]} if args else {"op": op}
    if args:
        raise InstructionError("malformed", f"usage: {op} (takes no arguments)")
    return {"op": op}


def parse_line(line: str | bytes, image_size: tuple[int, int], categories: tuple[str, ...]) -> Request:
    """Parse one instruction line; raise InstructionError(reason, message) when it is not valid.

    image_size is (width, height) of the camera image; categories the names the detector knows.
    """
    if isinstance(line, bytes):
        if len(line) > MAX_LINE_LENGTH:
            raise InstructionError("line_too_long", f"instruction longer than {MAX_LINE_LENGTH} bytes")
        try:
            line = line.decode("utf-8")
        except UnicodeDecodeError:
            raise InstructionError("malformed", "instruction is not UTF-8 text") from None
    if len(line.encode("utf-8")) > MAX_LINE_LENGTH:
        raise InstructionError("line_too_long", f"instruction longer than {MAX_LINE_LENGTH} bytes")
    line = line.strip()
    if not line:
        raise InstructionError("malformed", "empty instruction")
    fields = _from_json(line) if line.startswith("{") else _from_text(line)
    op = fields["op"].lower()
    if op == "click":
        if "u" not in fields or "v" not in fields:
            raise InstructionError("malformed", 'a click needs "u" and "v" pixel coordinates')
        u, v = _as_int(fields["u"], "u"), _as_int(fields["v"], "v")
        width, height = image_size
        if not (0 <= u < width and 0 <= v < height):
            raise InstructionError(
                "outside_image", f"pixel ({u}, {v}) is outside the {width}x{height} camera image"
            )
        return Request("click", u=u, v=v)
    if op == "grasp":
        category = fields.get("category")
        if not isinstance(category, str) or not category:
            raise InstructionError("malformed", 'a grasp needs a "category" name')
        category = category.lower()
        if category not in categories:
            raise InstructionError(
                "unknown_category", f"unknown category {category!r}; known categories: {', '.join(categories)}"
            )
        return Request("grasp", category=category)
    if op == "cancel":
        target = fields.get("id")
        return Request("cancel", target_id=None if target is None else _as_int(target, "id"))
    if op in CONTROL_OPS:
        return Request(op)
    raise InstructionError(
        "malformed", f"unknown instruction {op!r}; expected one of: {', '.join(GRASP_OPS + CONTROL_OPS)}"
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

    def cancel_current(self, reason: str = "cancelled") -> Instruction | None:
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

    def cancel_reason(self, instruction_id: int) -> str | None:
        return self.cancelled.get(instruction_id)

    @property
    def idle(self) -> bool:
        return self.current is None and not self.pending

"""The tick loop: instructions in, one tree tick, then ``robot.advance(1 / tick_hz)``: ticks and physics in lockstep.

Each loop iteration (one tick):
  1. handle every instruction line that arrived (acknowledge, queue, cancel, stop, ...);
  2. tick the tree once;
  3. with ``reproducible``, wait for the worker jobs the leaves started (so
     robot time does not depend on how fast this computer computes: a seed
     gives the same run every time); the leaves themselves never block;
  4. let 1/tick_hz seconds of robot time pass (the simulation steps its physics,
     sleeping to follow the wall clock when it was made with ``realtime``).

The simulation without real-time pacing runs reproducible, and its clock
stands still while there is nothing to do (no instruction running or
queued): the loop then sleeps on the inbox instead of spinning physics, so
waiting costs no CPU and a run does not depend on when instructions arrive.
With ``--realtime`` robot time follows the wall clock (also when idle) and
perception takes the robot time it takes, as on the real arm.

``idle_hooks`` run on the loop's thread between iterations while no
instruction runs or is queued (at least every IDLE_POLL_S): work that must
happen on the thread that owns the robot (pybullet's client), such as the
console's preview image, but must never delay a cycle's tick.

A ``cancel`` handled in step 1 pre-empts the cycle in step 2 of the same
iteration (the cancel guard fails and the running stage is terminated, a
moving arm is stopped), so the arm stops before the next physics step; a
``stop`` also calls ``arm.stop()`` directly in step 1.
"""
from __future__ import annotations

import math
import queue
import sys
from typing import Callable

import py_trees

from executive.behaviours.base import stage_label
from executive.defaults import DEFAULT_TICK_HZ, MAX_TICK_HZ, MIN_TICK_HZ
from executive.errors import CycleReason, Rejection, bug_line
from executive.instructions import GRASP_OPS, InstructionError, parse_line
from executive.stack import Stack

EXIT_OK = 0
IDLE_POLL_S = 0.1  # wall seconds between interrupt checks while idle


class Runner:
    """Drives one tree on one stack.

    Thread-safe entry points (channels and signal handlers call these; the work
    happens on the loop's thread): ``submit`` / ``submit_lines``, ``refuse_line``,
    ``end_of_input``, ``connect``, ``disconnect``, ``interrupt``.
    """

    def __init__(
        self, tree: py_trees.trees.BehaviourTree, stack: Stack, tick_hz: float = DEFAULT_TICK_HZ, reproducible: bool = True
    ):
        if not (math.isfinite(tick_hz) and MIN_TICK_HZ <= tick_hz <= MAX_TICK_HZ):
            raise ValueError(f"tick rate must be {MIN_TICK_HZ:g}..{MAX_TICK_HZ:g} Hz, got {tick_hz}")
        self.tree = tree
        self.stack = stack
        self.dt = 1.0 / tick_hz
        self.reproducible = reproducible
        self.inbox: queue.Queue = queue.Queue()
        self.quitting = False
        self.ticks = 0
        self._closers: dict[str, Callable[[], None]] = {}  # client -> close its connection once flushed (TCP)
        self._leaving: set[str] = set()  # clients that sent quit or closed: closed once their cycles reported
        self._interrupted: int | None = None
        self._is_set_up = False
        self.idle_hooks: list[Callable[[], None]] = []

    # -- thread-safe entry points ------------------------------------------------------------
    def submit(self, line: str | bytes, client: str = "stdin") -> None:
        """Hand one instruction line to the loop (from any thread)."""
        self.submit_lines([line], client)

    def submit_lines(self, lines: list[str | bytes], client: str = "stdin") -> None:
        """Hand several lines at once: the loop handles them together, in order."""
        if lines:
            self.inbox.put(("lines", client, list(lines)))

    def refuse_line(self, client: str, reason: Rejection, message: str, line: str | bytes) -> None:
        """A channel's own verdict on a line it will not pass on: the client gets it as a rejection ack."""
        self.inbox.put(("refuse", client, (reason, message, line)))

    def end_of_input(self, client: str = "stdin") -> None:
        """The client's input ended: like ``quit`` (stdin: the executive; TCP: that connection), without an ack."""
        self.inbox.put(("end", client, None))

    def connect(self, client: str, send: Callable[[dict], None], close: Callable[[], None]) -> None:
        """A new connection: its replies go through ``send``; ``close`` ends it after what was sent."""
        self.inbox.put(("connect", client, (send, close)))

    def disconnect(self, client: str) -> None:
        """The connection is gone: nothing more is sent to it (its queued cycles still run and log)."""
        self.inbox.put(("gone", client, None))

    def interrupt(self, code: int = 130) -> None:
        """Ctrl-C / SIGTERM: stop the arm and leave the loop at the next iteration with ``code``."""
        self._interrupted = code

    # -- the loop ---------------------------------------------------------------------------------
    def setup(self) -> None:
        if not self._is_set_up:
            self.tree.setup(stack=self.stack)
            self._is_set_up = True

    def step(self) -> None:
        """One iteration: instructions, one tick, advance robot time."""
        self.handle_inbox()
        self._tick()
        self.ticks += 1
        self._close_finished_clients()
        if self.reproducible:
            while not self.stack.wait_for_work(timeout=0.1):
                if self._interrupted is not None:
                    return  # Ctrl-C / SIGTERM must not wait for a long (or stuck) job
        self.stack.robot.advance(self.dt)

    def _tick(self) -> None:
        """One tick of the tree. A bug in a leaf's own update costs its cycle, not the executive: the arm is
        stopped, the instruction reports ``internal_error``, and the tree starts over at the next instruction."""
        try:
            self.tree.tick()
        except BrokenPipeError:
            raise
        except Exception as exc:
            self.stack.robot.arm.stop()
            print(f"executive: internal error in the tree: {bug_line(exc)}", file=sys.stderr)
            self.tree.root.stop(py_trees.common.Status.INVALID)
            current = self.stack.instructions.current
            if current is not None:
                self._result_without_cycle(current, CycleReason.INTERNAL_ERROR, bug_line(exc))

    @property
    def finished(self) -> bool:
        return self.quitting and self.stack.instructions.idle

    def run(self) -> int:
        """Loop until ``quit`` / end of input with no cycle left (exit 0) or an interrupt (its code)."""
        self.setup()
        while True:
            if self._interrupted is not None:
                return self._shutdown(self._interrupted)
            if self.reproducible and self.stack.instructions.idle and self.inbox.empty():
                try:
                    self._handle_item(*self.inbox.get(timeout=IDLE_POLL_S))
                except queue.Empty:
                    pass
                self._close_finished_clients()
            else:
                try:
                    self.step()
                except BaseException:
                    self.stack.robot.arm.stop()  # whatever went wrong, the arm does not keep moving
                    raise
            if self.stack.instructions.idle and self.inbox.empty():
                self._run_idle_hooks()
            if self.finished:
                self.handle_inbox()  # lines that came after quit are answered, not lost
                self.stack.robot.arm.stop()
                return EXIT_OK

    def _run_idle_hooks(self) -> None:
        for hook in self.idle_hooks:
            try:
                hook()
            except Exception as exc:  # an observer's bug must not stop the executive
                print(f"executive: internal error between ticks: {bug_line(exc)}", file=sys.stderr)

    def run_until(self, condition: Callable[[], bool], max_ticks: int) -> bool:
        """Step until ``condition()`` holds (True) or ``max_ticks`` pass (False); for tests and benchmarks."""
        self.setup()
        for _ in range(max_ticks):
            self.step()
            if condition():
                return True
        return False

    def _shutdown(self, code: int) -> int:
        self.stack.robot.arm.stop()
        self.tree.root.stop(py_trees.common.Status.INVALID)  # terminates the running stage: workers dropped
        queue_ = self.stack.instructions
        withdrawn = ([queue_.current] if queue_.current is not None else []) + queue_.drop_pending()
        for instruction in withdrawn:
            self._result_without_cycle(instruction, CycleReason.INTERRUPTED, "the executive was interrupted")
        queue_.current = None
        return code

    # -- instructions -----------------------------------------------------------------------------
    def handle_inbox(self) -> None:
        while True:
            try:
                item = self.inbox.get_nowait()
            except queue.Empty:
                return
            self._handle_item(*item)

    def _handle_item(self, kind: str, client: str, payload) -> None:
        if kind == "lines":
            for line in payload:
                self.handle_line(line, client)
        elif kind == "refuse":
            reason, message, line = payload
            self._reject(client, reason, message, line)
        elif kind == "end":
            if client == "stdin":
                self.quitting = True
            else:
                self._leaving.add(client)
        elif kind == "connect":
            send, close = payload
            self.stack.events.replies[client] = send
            self._closers[client] = close
        elif kind == "gone":
            self.stack.events.replies.pop(client, None)
            self.stack.events.subscribers.pop(client, None)
            self._closers.pop(client, None)
            self._leaving.discard(client)

    def _close_finished_clients(self) -> None:
        """Close the connections that said quit once the results of their own instructions have gone out."""
        for client in list(self._leaving):
            if not self.stack.instructions.serves(client):
                self._leaving.discard(client)
                self.stack.events.replies.pop(client, None)
                self.stack.events.subscribers.pop(client, None)
                close = self._closers.pop(client, None)
                if close is not None:
                    close()

    def _ack(self, client: str, **fields) -> dict:
        return self.stack.events.emit("ack", to=client, **fields)

    def _reject(self, client: str, reason: Rejection, message: str, line) -> dict:
        text = line.decode("utf-8", "replace") if isinstance(line, bytes) else str(line)
        return self._ack(client, accepted=False, reason=reason, message=message, line=text[:200].strip())

    def _result_without_cycle(self, instruction, reason: CycleReason, message: str) -> None:
        """The result of an instruction whose cycle did not get to report: withdrawn before it began, or ended
        by an interrupt or a bug (then with what its events said so far)."""
        fields = self.stack.results.result(instruction, False, self.stack.robot.now(), (reason, message))
        self.stack.events.emit("result", to=instruction.client, **fields)
        self.stack.instructions.finish(instruction.id)

    def handle_line(self, line: str | bytes, client: str) -> None:
        """Answer one line with exactly one ack (none for a blank line), whatever the line holds."""
        try:
            self._handle_line(line, client)
        except BrokenPipeError:
            raise  # the reader of stdout went away: the command ends (executive.cli), the arm stopped by run()
        except Exception as exc:  # a bug costs this line its instruction, never the executive or other clients
            print(f"executive: internal error handling a line from {client}: {bug_line(exc)}", file=sys.stderr)
            self._reject(client, Rejection.INTERNAL_ERROR, bug_line(exc), line)

    def _handle_line(self, line: str | bytes, client: str) -> None:
        text = line.decode("utf-8", "replace") if isinstance(line, bytes) else line
        if not text.strip():
            return  # a blank line is not an instruction
        if self.quitting or client in self._leaving:
            who = "the executive is finishing its queued cycles and will exit" if self.quitting \
                else "this connection sent quit; open a new one"
            self._reject(client, Rejection.AFTER_QUIT, f"{who}: the line was not run", line)
            return
        queue_ = self.stack.instructions
        try:
            request = parse_line(line, self.stack.image_size, self.stack.categories)
        except InstructionError as exc:
            self._reject(client, exc.reason, str(exc), line)
            return
        if request.op == "grasp" and self.stack.detector is None:
            self._reject(client, Rejection.DETECTOR_UNAVAILABLE, f"category grasps need the detector: {self.stack.detector_error}", line)
            return
        if request.op in GRASP_OPS:
            ahead = len(queue_.pending) + (queue_.current is not None)
            instruction = queue_.accept(request, client)
            self._ack(client, accepted=True, id=instruction.id, queued=ahead, **instruction.describe())
        elif request.op == "cancel":
            self._cancel(request.target_id, client, line)
        elif request.op == "stop":
            self.stack.robot.arm.stop()
            stopped = queue_.cancel_current(CycleReason.STOPPED)
            dropped = queue_.drop_pending()
            self._ack(
                client, accepted=True, id=queue_.new_id(), op="stop",
                cancels=[i.id for i in ([stopped] if stopped else []) + dropped],
            )
            for instruction in dropped:
                self._result_without_cycle(instruction, CycleReason.STOPPED, "withdrawn by stop before its cycle began")
        elif request.op == "status":
            self._ack(client, accepted=True, id=queue_.new_id(), op="status", state=self.status())
        elif request.op == "subscribe":
            send = self.stack.events.replies.get(client)
            if send is None:
                self._reject(client, Rejection.ALREADY_RECEIVES_EVENTS, "this channel already receives every event", line)
                return
            self.stack.events.subscribers[client] = send
            self._ack(client, accepted=True, id=queue_.new_id(), op="subscribe")
        elif request.op == "quit":
            self._ack(client, accepted=True, id=queue_.new_id(), op="quit", pending=len(queue_.pending) + (queue_.current is not None))
            if client in self._closers:
                self._leaving.add(client)
            else:
                self.quitting = True

    def _cancel(self, target_id: int | None, client: str, line) -> None:
        queue_ = self.stack.instructions
        current = queue_.current
        if target_id is None and current is None:
            if not queue_.pending:
                self._reject(client, Rejection.NOTHING_TO_CANCEL, "no grasp cycle is running or queued", line)
                return
            target_id = queue_.pending[0].id  # the cycle about to start
        if current is not None and target_id in (None, current.id):
            queue_.cancel_current(CycleReason.CANCELLED)
            self._ack(client, accepted=True, id=queue_.new_id(), op="cancel", cancels=current.id)
            return
        withdrawn = queue_.remove_pending(target_id)
        if withdrawn is None:
            self._reject(client, Rejection.UNKNOWN_ID, f"no running or queued instruction has id {target_id}", line)
            return
        self._ack(client, accepted=True, id=queue_.new_id(), op="cancel", cancels=target_id)
        self._result_without_cycle(withdrawn, CycleReason.CANCELLED, "withdrawn by cancel before its cycle began")

    def status(self) -> dict:
        queue_ = self.stack.instructions
        tip = self.tree.root.tip()
        current = queue_.current
        return {
            "running": None if current is None else {"id": current.id, **current.describe()},
            "stage": None if current is None or tip is None else stage_label(tip.name),
            "queued": [i.id for i in queue_.pending],
            "robot_time": round(self.stack.robot.now(), 4),
            "quitting": self.quitting,
        }


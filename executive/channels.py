"""Instruction channels: a stdin reader thread and a TCP server (``--listen HOST:PORT``).

Each channel hands lines to the runner (``runner.submit(line, client)``) and
registers a reply function so the client gets its own acknowledgements and
results (and every event after ``subscribe``). A line longer than
``MAX_LINE_LENGTH`` is passed on cut short, so the runner rejects it as
over-long, and the rest of it is skipped; reading never blocks the tick loop.

TCP: several clients at once, one line per instruction each way (JSON
events back). ``quit`` from a TCP client closes that client only; the
executive keeps serving until Ctrl-C / SIGTERM. The server binds to loopback
unless another address is named explicitly.
"""
from __future__ import annotations

import itertools
import os
import queue
import socket
import sys
import threading
from typing import Callable

from executive.errors import UserError
from executive.events import encode
from executive.instructions import MAX_LINE_LENGTH
from executive.runner import Runner


def read_lines(read_chunk: Callable[[], bytes]):
    """Yield lines (bytes, newline stripped) from ``read_chunk()`` (b"" = end of input).

    An over-long line is yielded cut to MAX_LINE_LENGTH + 1 bytes (so it is
    rejected as over-long) and the rest of it is skipped.
    """
    buffer = b""
    skipping = False
    while True:
        chunk = read_chunk()
        if not chunk:
            if buffer and not skipping:
                yield buffer.rstrip(b"\r")
            return
        buffer += chunk
        while True:
            newline = buffer.find(b"\n")
            if newline < 0:
                if len(buffer) > MAX_LINE_LENGTH and not skipping:
                    yield buffer[: MAX_LINE_LENGTH + 1]
                    skipping = True
                if skipping:
                    buffer = b""
                break
            line, buffer = buffer[:newline], buffer[newline + 1:]
            if skipping:
                skipping = False
                continue
            yield line.rstrip(b"\r")


def start_stdin_reader(runner: Runner, fd: int | None = None) -> threading.Thread:
    """Read instruction lines from stdin in a daemon thread; end of input reaches the runner as ``end_of_input``.

    Reads the file descriptor directly (no buffered stream): a daemon thread
    blocked inside a buffered stdin would abort the interpreter at exit.
    """
    fd = sys.stdin.fileno() if fd is None else fd

    def pump() -> None:
        try:
            for line in read_lines(lambda: os.read(fd, 65536)):
                runner.submit(line, "stdin")
        except OSError:
            pass
        finally:
            runner.end_of_input("stdin")

    thread = threading.Thread(target=pump, name="stdin-reader", daemon=True)
    thread.start()
    return thread


def parse_listen(text: str) -> tuple[str, int]:
    """``HOST:PORT`` or ``PORT`` (loopback) -> (host, port); UserError on a bad value."""
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = "127.0.0.1", text
    try:
        number = int(port)
    except ValueError:
        raise UserError(f"--listen {text!r}: expected HOST:PORT (e.g. 127.0.0.1:7000)") from None
    if not 0 <= number <= 65535:
        raise UserError(f"--listen {text!r}: port must be 0..65535")
    return host or "127.0.0.1", number


class _Client:
    """One TCP connection: a reader thread feeding the runner and a writer thread draining its outbox."""

    def __init__(self, name: str, sock: socket.socket, runner: Runner):
        self.name = name
        self.sock = sock
        self.runner = runner
        self.outbox: queue.Queue = queue.Queue()
        self.closed = threading.Event()

    def send(self, event: dict) -> None:
        if not self.closed.is_set():
            self.outbox.put(encode(event).encode("utf-8") + b"\n")

    def close(self) -> None:
        """Close after the replies queued so far have been written."""
        self.outbox.put(None)

    def _write(self) -> None:
        try:
            while True:
                data = self.outbox.get()
                if data is None:
                    break
                self.sock.sendall(data)
        except OSError:
            pass
        finally:
            self.closed.set()
            try:
                self.sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            self.sock.close()

    def _read(self) -> None:
        try:
            for line in read_lines(lambda: self.sock.recv(65536)):
                if self.closed.is_set():
                    break
                self.runner.submit(line, self.name)
        except OSError:
            pass
        finally:
            self.runner.inbox.put((self.name, None))
            self.close()

    def start(self) -> None:
        threading.Thread(target=self._write, name=f"{self.name}-writer", daemon=True).start()
        threading.Thread(target=self._read, name=f"{self.name}-reader", daemon=True).start()


class TcpServer:
    """Accepts clients on (host, port) in a daemon thread; ``address`` is the bound (host, port)."""

    def __init__(self, runner: Runner, host: str = "127.0.0.1", port: int = 0):
        self.runner = runner
        try:
            self.sock = socket.create_server((host, port), reuse_port=False)
        except OSError as exc:
            raise UserError(f"--listen {host}:{port}: cannot listen ({exc.strerror})") from None
        self.address = self.sock.getsockname()[:2]
        self._ids = itertools.count(1)
        self.clients: dict[str, _Client] = {}

    def _accept(self) -> None:
        while True:
            try:
                sock, _ = self.sock.accept()
            except OSError:
                return
            name = f"tcp-{next(self._ids)}"
            client = _Client(name, sock, self.runner)
            self.clients[name] = client
            self.runner.stack.events.replies[name] = client.send
            self.runner.closers[name] = client.close
            client.start()

    def start(self) -> "TcpServer":
        threading.Thread(target=self._accept, name="tcp-accept", daemon=True).start()
        return self

    def close(self) -> None:
        self.sock.close()
        for client in list(self.clients.values()):
            client.close()

"""Instruction channels: a stdin reader thread and a TCP server (``--listen HOST:PORT``).

Each channel hands whole lines to the runner (``runner.submit_lines``) and,
for TCP, registers each connection with the runner (``runner.connect``) so the
client gets its own acknowledgements and results (and every event after
``subscribe``). A line longer than ``MAX_LINE_LENGTH`` is passed on cut short,
so the runner rejects it as over-long, and the rest of it is skipped; reading
never blocks the tick loop.

TCP: one thread serves every connection (a selector), so a client costs a
socket, not threads. A line is a line only once its newline has arrived: a
fragment left when a client closes is refused (``incomplete_line``), never
run. ``quit`` from a TCP client (or closing its sending side) ends that client
only, once the results of its own instructions have been sent; the executive
keeps serving until Ctrl-C / SIGTERM.

Who may connect: the server binds to loopback unless another address is named.
Any other address needs a shared secret (``--token-file``): a client's first
line must then be ``auth TOKEN`` (compared in constant time), or it is refused
and closed. There is no TLS: beyond a trusted network, tunnel the port (for
example ``ssh -L 7000:127.0.0.1:7000 robot-pc``) and keep the executive on
loopback. At most ``max_clients`` connections are served at once; one that
sends nothing and receives nothing for ``idle_timeout_s`` is closed.
"""
from __future__ import annotations

import hmac
import ipaddress
import itertools
import json
import os
import selectors
import socket
import sys
import threading
import time
from pathlib import Path

from executive.defaults import DEFAULT_IDLE_TIMEOUT_S, DEFAULT_MAX_CLIENTS
from executive.errors import Rejection, UserError, bug_line
from executive.events import encode
from executive.instructions import MAX_LINE_LENGTH
from executive.runner import Runner

AUTH_TIMEOUT_S = 10.0  # a client that must authenticate has this long to send its first line
MAX_OUTBOX_BYTES = 4 << 20  # a client that reads nothing while this much waits for it is dropped
MIN_TOKEN_LENGTH = 16
SELECT_S = 0.25  # the server thread's longest sleep: timeouts and close() are checked this often
CLOSE_FLUSH_S = 1.0  # on close(), how long queued replies may take to leave


class LineReader:
    """Splits a byte stream into lines (newline stripped, and a trailing carriage return).

    An over-long line comes out cut to MAX_LINE_LENGTH + 1 bytes (so it is
    rejected as over-long) and the rest of it is skipped.
    """

    def __init__(self) -> None:
        self._buffer = b""
        self._skipping = False

    def feed(self, chunk: bytes) -> list[bytes]:
        """The lines that ``chunk`` completes."""
        lines = []
        self._buffer += chunk
        while True:
            newline = self._buffer.find(b"\n")
            if newline < 0:
                if len(self._buffer) > MAX_LINE_LENGTH and not self._skipping:
                    lines.append(self._buffer[: MAX_LINE_LENGTH + 1])
                    self._skipping = True
                if self._skipping:
                    self._buffer = b""
                return lines
            line, self._buffer = self._buffer[:newline], self._buffer[newline + 1:]
            if self._skipping:
                self._skipping = False
                continue
            lines.append(line.rstrip(b"\r"))

    def leftover(self) -> bytes:
        """What came after the last newline (at end of input: a line without its newline), b"" if nothing."""
        return b"" if self._skipping else self._buffer.rstrip(b"\r")


def start_stdin_reader(runner: Runner, fd: int | None = None) -> threading.Thread:
    """Read instruction lines from stdin in a daemon thread; end of input reaches the runner as ``end_of_input``.

    Reads the file descriptor directly (no buffered stream): a daemon thread
    blocked inside a buffered stdin would abort the interpreter at exit. The
    lines of one read reach the runner together, so those after a ``quit`` are
    answered (rejected) rather than lost when the executive exits.
    """
    fd = sys.stdin.fileno() if fd is None else fd

    def pump() -> None:
        reader = LineReader()
        try:
            while chunk := os.read(fd, 65536):
                runner.submit_lines(reader.feed(chunk), "stdin")
            # A file's last line may lack its newline (printf 'quit'): on stdin that is still a line.
            runner.submit_lines([reader.leftover()], "stdin")
        except OSError:
            pass
        finally:
            runner.end_of_input("stdin")

    thread = threading.Thread(target=pump, name="stdin-reader", daemon=True)
    thread.start()
    return thread


def parse_listen(text: str, option: str = "--listen") -> tuple[str, int]:
    """``HOST:PORT`` or ``PORT`` (loopback) -> (host, port); UserError, naming ``option``, on a bad value."""
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = "127.0.0.1", text
    host = host.strip("[]")
    try:
        number = int(port)
    except ValueError:
        raise UserError(f"{option} {text!r}: expected [HOST:]PORT (e.g. 127.0.0.1:7000 or 7000)") from None
    if not 0 <= number <= 65535:
        raise UserError(f"{option} {text!r}: port must be 0..65535")
    return host or "127.0.0.1", number


def is_loopback(host: str) -> bool:
    """Whether only this machine can reach ``host`` (a loopback address or ``localhost``)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False  # a host name: it may resolve to any interface


def guarded_address(text: str, option: str, token: bytes | None, asks: str, verb: str) -> tuple[str, int]:
    """(host, port) of ``option``'s ``[HOST:]PORT``; UserError when it is malformed, or off loopback without a token
    (``asks``: how a client gives the token; ``verb``: what the option does, "listen" or "serve")."""
    host, port = parse_listen(text, option)
    if token is None and not is_loopback(host):
        raise UserError(f"{option} {text} lets other machines drive the arm: give a shared secret with --token-file "
                        f"FILE ({asks}), or {verb} on 127.0.0.1 and tunnel (ssh -L PORT:127.0.0.1:PORT)")
    return host, port


def listening_socket(host: str, port: int, option: str) -> socket.socket:
    """A socket listening on (host, port); UserError, naming ``option``, when it cannot be had (a port in use)."""
    try:
        return socket.create_server((host, port), family=socket.AF_INET6 if ":" in host else socket.AF_INET)
    except (OSError, OverflowError) as exc:
        raise UserError(f"{option} {host}:{port}: cannot listen ({getattr(exc, 'strerror', None) or exc}); "
                        f"name another port, or {option} {host}:0 for any free one") from None


def read_token_file(path: Path) -> bytes:
    """The shared secret in ``path`` (surrounding whitespace ignored); UserError when it is unusable."""
    try:
        token = path.read_bytes().strip()
    except OSError as exc:
        raise UserError(f"--token-file {path}: cannot read it ({exc.strerror})") from None
    if len(token) < MIN_TOKEN_LENGTH or not all(33 <= byte < 127 for byte in token):
        raise UserError(f"--token-file {path}: the token must be at least {MIN_TOKEN_LENGTH} printable ASCII characters "
                        "without spaces (for example: python3 -c 'import secrets; print(secrets.token_urlsafe(32))')")
    return token


def _offered_token(line: bytes) -> bytes | None:
    """The token of an ``auth TOKEN`` or ``{"op": "auth", "token": "..."}`` line, None for any other line."""
    text = line.strip()
    if text.startswith(b"{"):
        try:
            obj = json.loads(text) if text.count(b"{") == 1 else None  # flat objects only
        except ValueError:
            return None
        if isinstance(obj, dict) and obj.get("op") == "auth" and isinstance(obj.get("token"), str):
            return obj["token"].encode("utf-8", "replace")
        return None
    words = text.split()
    return words[1] if len(words) == 2 and words[0].lower() == b"auth" else None


def auth_ack(line: bytes, token: bytes) -> dict:
    """The answer to a client's first line when a token is needed: accepted, or refused with its reason."""
    offered = _offered_token(line)
    if offered is not None and hmac.compare_digest(offered, token):
        return {"event": "ack", "accepted": True, "op": "auth"}
    message = "wrong token" if offered is not None else "this executive needs a token: send 'auth TOKEN' as the first line"
    return {"event": "ack", "accepted": False, "op": "auth", "reason": Rejection.UNAUTHORIZED, "message": message}


class _Connection:
    """One TCP client: its socket, the bytes waiting for it, and where its session stands."""

    def __init__(self, name: str, sock: socket.socket, peer: str, authenticated: bool):
        self.name = name
        self.sock = sock
        self.peer = peer
        self.reader = LineReader()
        self.outbox = bytearray()
        self.lock = threading.Lock()  # outbox and close_after_flush are set from the runner's thread
        self.authenticated = authenticated
        self.registered = False  # the runner knows it (after authentication)
        self.open = True
        self.reading = True
        self.close_after_flush = False
        self.interest = 0  # the selector events it is registered for (0: not registered)
        self.opened_at = self.last_active = time.monotonic()


class TcpServer:
    """Serves instruction clients on (host, port) from one daemon thread; ``address`` is the bound (host, port).

    ``token`` (bytes) makes every client authenticate with its first line.
    """

    def __init__(self, runner: Runner, host: str = "127.0.0.1", port: int = 0, token: bytes | None = None,
                 max_clients: int = DEFAULT_MAX_CLIENTS, idle_timeout_s: float = DEFAULT_IDLE_TIMEOUT_S):
        self.runner = runner
        self.token = token
        self.max_clients = max_clients
        self.idle_timeout_s = idle_timeout_s
        self.sock = listening_socket(host, port, "--listen")
        self.sock.setblocking(False)
        self.address = self.sock.getsockname()[:2]
        self._ids = itertools.count(1)
        self._connections: dict[socket.socket, _Connection] = {}
        self._selector = selectors.DefaultSelector()
        self._wake_read, self._wake_write = socket.socketpair()
        self._wake_read.setblocking(False)
        self._wake_write.setblocking(False)
        self._stopping = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="tcp-server", daemon=True)

    @property
    def connections(self) -> int:
        """How many clients are connected now (also those still to authenticate)."""
        return len(self._connections)

    def start(self) -> "TcpServer":
        self._selector.register(self.sock, selectors.EVENT_READ, "listen")
        self._selector.register(self._wake_read, selectors.EVENT_READ, "wake")
        self._thread.start()
        return self

    def close(self) -> None:
        """Stop accepting, give queued replies CLOSE_FLUSH_S to leave, close every connection."""
        self._stopping.set()
        self._wake()
        if self._thread.is_alive():
            self._thread.join(timeout=CLOSE_FLUSH_S + 2 * SELECT_S)
        else:
            self._release()

    # -- called from the runner's thread ------------------------------------------------------
    def _send(self, connection: _Connection, event: dict) -> None:
        data = encode(event).encode("utf-8") + b"\n"
        with connection.lock:
            if not connection.open:
                return
            connection.outbox += data
        self._wake()

    def _close_when_flushed(self, connection: _Connection) -> None:
        with connection.lock:
            connection.close_after_flush = True
        self._wake()

    def _wake(self) -> None:
        try:
            self._wake_write.send(b"\0")
        except (BlockingIOError, OSError):
            pass  # a wake-up is already pending, or the server is closed

    # -- the server thread --------------------------------------------------------------------
    def _serve(self) -> None:
        try:
            while not self._stopping.is_set():
                for key, mask in self._selector.select(SELECT_S):
                    if key.data == "listen":
                        self._accept()
                    elif key.data == "wake":
                        self._drain_wake()
                    else:
                        self._serve_one(key.data, mask)
                self._tend()
            self._flush_all(time.monotonic() + CLOSE_FLUSH_S)
        finally:
            self._release()

    def _serve_one(self, connection: _Connection, mask: int) -> None:
        try:
            if mask & selectors.EVENT_READ and connection.reading:
                self._read(connection)
            if mask & selectors.EVENT_WRITE and connection.open:
                self._write(connection)
        except Exception as exc:  # a bug must cost this connection, not every client's
            print(f"executive run: internal error serving {connection.name}: {bug_line(exc)}", file=sys.stderr)
            self._drop(connection)

    def _drain_wake(self) -> None:
        try:
            while self._wake_read.recv(4096):
                pass
        except (BlockingIOError, OSError):
            pass

    def _accept(self) -> None:
        try:
            sock, peer = self.sock.accept()
        except (BlockingIOError, OSError):
            return
        sock.setblocking(False)
        name = f"tcp-{next(self._ids)}"
        connection = _Connection(name, sock, f"{peer[0]}:{peer[1]}", authenticated=self.token is None)
        if len(self._connections) >= self.max_clients:
            self._notice(connection, "refused", Rejection.TOO_MANY_CLIENTS,
                         f"the executive serves at most {self.max_clients} clients at once; try again later")
            self._hang_up(connection)
            return
        self._connections[sock] = connection
        self._watch(connection, selectors.EVENT_READ)
        if connection.authenticated:
            self._register(connection)

    def _register(self, connection: _Connection) -> None:
        connection.registered = True
        self.runner.connect(connection.name, lambda event: self._send(connection, event),
                            lambda: self._close_when_flushed(connection))

    def _notice(self, connection: _Connection, status: str, reason: Rejection, message: str) -> None:
        """A line from the server itself about this connection (it never reaches the runner's log)."""
        event = {"event": "connection", "status": status, "reason": reason, "message": message}
        with connection.lock:
            connection.outbox += encode(event).encode("utf-8") + b"\n"
            try:
                sent = connection.sock.send(connection.outbox)
                del connection.outbox[:sent]
            except OSError:
                pass

    def _read(self, connection: _Connection) -> None:
        try:
            data = connection.sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            self._drop(connection)
            return
        connection.last_active = time.monotonic()
        if not data:
            self._end_of_input(connection)
            return
        lines = connection.reader.feed(data)
        if not connection.authenticated and lines:
            if not self._authenticate(connection, lines.pop(0)):
                return
        if lines:
            self.runner.submit_lines(lines, connection.name)

    def _authenticate(self, connection: _Connection, line: bytes) -> bool:
        ack = auth_ack(line, self.token)
        accepted = ack["accepted"]
        if not accepted:
            print(f"executive run: refused {connection.peer} ({ack['message']})", file=sys.stderr)
            self._stop_reading(connection)
        with connection.lock:
            connection.outbox += encode(ack).encode("utf-8") + b"\n"
            connection.close_after_flush = not accepted
        if accepted:
            connection.authenticated = True
            self._register(connection)
        return accepted

    def _stop_reading(self, connection: _Connection) -> None:
        connection.reading = False
        connection.reader = LineReader()

    def _end_of_input(self, connection: _Connection) -> None:
        """The client closed its sending side: refuse a cut-off line, then close once its results are out."""
        rest = connection.reader.leftover()
        self._stop_reading(connection)
        if not connection.registered:
            with connection.lock:
                connection.close_after_flush = True
            return
        if rest.strip():
            self.runner.refuse_line(connection.name, Rejection.INCOMPLETE_LINE,
                                    "the connection closed before this line's newline arrived: it was not run", rest)
        self.runner.end_of_input(connection.name)

    def _write(self, connection: _Connection) -> None:
        with connection.lock:
            if not connection.outbox:
                return
            try:
                sent = connection.sock.send(connection.outbox)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                sent = -1
            if sent > 0:
                del connection.outbox[:sent]
        if sent < 0:
            self._drop(connection)
        else:
            connection.last_active = time.monotonic()

    def _tend(self) -> None:
        """Per loop: close what is flushed, time out the silent, drop who reads nothing, update interest."""
        now = time.monotonic()
        for connection in list(self._connections.values()):
            with connection.lock:
                pending, closing = len(connection.outbox), connection.close_after_flush
            if closing and not pending:
                self._drop(connection)
            elif pending > MAX_OUTBOX_BYTES:
                print(f"executive run: dropped {connection.name} ({connection.peer}): it reads nothing", file=sys.stderr)
                self._drop(connection)
            elif not connection.authenticated and now - connection.opened_at > AUTH_TIMEOUT_S:
                self._notice(connection, "closed", Rejection.AUTH_TIMEOUT, f"no 'auth TOKEN' line within {AUTH_TIMEOUT_S:g} s")
                self._drop(connection)
            elif connection.reading and now - connection.last_active > self.idle_timeout_s:
                self._notice(connection, "closed", Rejection.IDLE_TIMEOUT,
                             f"nothing sent or received for {self.idle_timeout_s:g} s (send status to keep a connection open)")
                self._drop(connection)
            else:
                self._watch(connection, (selectors.EVENT_READ if connection.reading else 0)
                            | (selectors.EVENT_WRITE if pending else 0))

    def _watch(self, connection: _Connection, events: int) -> None:
        """Register the connection with the selector for ``events`` (0: not at all, so a closed side cannot spin)."""
        if events == connection.interest:
            return
        if connection.interest == 0:
            self._selector.register(connection.sock, events, connection)
        elif events == 0:
            self._selector.unregister(connection.sock)
        else:
            self._selector.modify(connection.sock, events, connection)
        connection.interest = events

    def _flush_all(self, deadline: float) -> None:
        while time.monotonic() < deadline and any(c.outbox for c in self._connections.values()):
            for connection in list(self._connections.values()):
                self._write(connection)
            time.sleep(0.01)

    def _drop(self, connection: _Connection) -> None:
        if self._connections.pop(connection.sock, None) is None:
            return
        with connection.lock:
            connection.open = False
        self._watch(connection, 0)
        if connection.registered:
            self.runner.disconnect(connection.name)
        self._hang_up(connection)

    @staticmethod
    def _hang_up(connection: _Connection) -> None:
        try:
            connection.sock.shutdown(socket.SHUT_RDWR)
        except OSError:
            pass
        connection.sock.close()

    def _release(self) -> None:
        for connection in list(self._connections.values()):
            self._drop(connection)
        for sock in (self.sock, self._wake_read, self._wake_write):
            sock.close()
        self._selector.close()

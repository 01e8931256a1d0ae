"""A soak over TCP on the real tree and sim stack: several clients send a few hundred seeded random lines
(grasps, cancels, stops, status, garbage, over-long and cut-off lines) and drop their connections at random.

Asserted: one ack per line, one result per accepted grasp (in the log, and on the connection that asked
for it when it stayed open), no internal error, no thread or file-descriptor leak, bounded memory, and an
executive that still answers at the end. Bounded in time: every wait has a deadline.
"""
from __future__ import annotations

import json
import os
import random
import socket
import threading
import time

from executive.channels import TcpServer

CLIENTS = 5
LINES_PER_CLIENT = 80
PAUSE_S = 0.25  # at most, between a client's lines: cycles get far enough to be cancelled while the arm moves
DEADLINE_S = 300.0
KINDS = {  # kind: weight
    "click": 16, "grasp": 6, "cancel": 5, "cancel_id": 4, "stop": 1, "status": 12, "garbage": 12,
    "unknown_category": 4, "outside": 4, "nested_json": 4, "huge_id": 4, "over_long": 3, "disconnect": 5,
}


def rss_bytes() -> int:
    with open("/proc/self/status") as status:
        for row in status:
            if row.startswith("VmRSS:"):
                return int(row.split()[1]) * 1024
    raise AssertionError("no VmRSS")


class SoakClient:
    """One client's script: its own seeded lines, reading each line's ack before the next."""

    def __init__(self, index: int, address, clicks: list[str], categories: tuple[str, ...]):
        self.rng = random.Random(1000 + index)
        self.address = address
        self.clicks = clicks
        self.categories = categories
        self.sent = 0
        self.acks: list[dict] = []
        self.results: list[dict] = []  # results received on the connection that asked for them
        self.accepted_here: set[int] = set()  # grasps accepted on the current connection
        self.connections = 0
        self.error: BaseException | None = None
        self._connect()

    def _connect(self) -> None:
        self.sock = socket.create_connection(self.address, timeout=60)
        self.stream = self.sock.makefile("rb")
        self.accepted_here = set()
        self.connections += 1

    def _read(self) -> dict | None:
        line = self.stream.readline()
        return json.loads(line) if line else None

    def _line(self, kind: str) -> bytes:
        rng = self.rng
        if kind == "click":
            return rng.choice(self.clicks).encode()
        if kind == "grasp":
            return f"grasp {rng.choice(self.categories)}".encode()
        if kind == "cancel":
            return b"cancel"
        if kind == "cancel_id":
            return f"cancel {rng.randint(1, 400)}".encode()
        if kind in ("stop", "status"):
            return kind.encode()
        if kind == "garbage":
            return bytes(rng.choice([b for b in range(256) if b not in (10, 13)]) for _ in range(rng.randint(1, 80)))
        if kind == "unknown_category":
            return b"grasp unicorn"
        if kind == "outside":
            return f'{{"op": "click", "u": {rng.randint(-10**6, 10**6)}, "v": -{rng.randint(1, 99)}}}'.encode()
        if kind == "nested_json":
            return b'{"op": "click", "u": ' + b"[" * rng.randint(3, 1000)
        if kind == "huge_id":
            return b'{"op": "cancel", "id": 1' + b"0" * rng.randint(20, 900) + b"}"
        return b"grasp " + b"x" * 2000  # over_long

    def send_one(self) -> None:
        kind = self.rng.choices(list(KINDS), weights=list(KINDS.values()))[0]
        if kind == "disconnect":  # abruptly, with grasps of this connection still queued or running
            self._close()
            self._connect()
            return
        line = self._line(kind)
        if not line.strip():
            line = b"status"
        self.sock.sendall(line + b"\n")
        self.sent += 1
        while True:  # results of earlier grasps may come before this line's ack
            event = self._read()
            assert event is not None, "the server closed a connection that did not quit"
            if event["event"] == "result":
                self.results.append(event)
                continue
            assert event["event"] == "ack", event
            self.acks.append(event)
            if event["accepted"] and event.get("op") in ("click", "grasp"):
                self.accepted_here.add(event["id"])
            time.sleep(self.rng.uniform(0.0, PAUSE_S))
            return

    def finish(self) -> None:
        """quit: the connection closes only once the results of its own grasps have been sent."""
        self.sock.sendall(b"quit\n")
        while (event := self._read()) is not None:
            if event["event"] == "result":
                self.results.append(event)
            else:
                self.acks.append(event)
        self._close()

    def _close(self) -> None:
        self.stream.close()  # the socket's descriptor stays open while its file object does
        self.sock.close()


def test_soak_over_tcp_loses_no_ack_no_result_and_leaks_nothing(make_harness):
    h = make_harness(scene="cluttered", seed=1)
    clicks = [h.click_on(i) for i in range(3)]
    # A dropped connection keeps its place until its queued grasps have reported: room for all of them.
    server = TcpServer(h.runner, "127.0.0.1", 0, max_clients=4 * CLIENTS).start()
    loop = threading.Thread(target=h.runner.run, name="soak-runner", daemon=True)
    loop.start()
    h.stack.submit(lambda: None).result()  # the stage worker's thread exists from here on
    started = time.monotonic()
    threads_before = threading.active_count()
    fds_before = len(os.listdir("/proc/self/fd"))
    rss_before = rss_bytes()
    try:
        clients = [SoakClient(i, server.address, clicks, h.stack.categories) for i in range(CLIENTS)]
        lines_done = threading.Barrier(CLIENTS + 1, timeout=DEADLINE_S)

        def script(client: SoakClient) -> None:
            try:
                for _ in range(LINES_PER_CLIENT):
                    client.send_one()
                lines_done.wait()
                lines_done.wait()  # the test sends stop in between, so that quit does not wait for a long queue
                client.finish()
            except BaseException as exc:  # reported by the test below
                client.error = exc
                lines_done.abort()

        workers = [threading.Thread(target=script, args=(c,), daemon=True) for c in clients]
        for worker in workers:
            worker.start()
        lines_done.wait()
        assert ask(server.address, b"stop").get("op") == "stop"
        lines_done.wait()
        for worker in workers:
            worker.join(timeout=max(1.0, DEADLINE_S - (time.monotonic() - started)))
        assert not any(worker.is_alive() for worker in workers), "a client hung"
        for client in clients:
            assert client.error is None, repr(client.error)

        # One ack per line on every connection (plus each quit's), none of them an internal error.
        for client in clients:
            assert len(client.acks) == client.sent + 1
            assert not [a for a in client.acks if a.get("reason") in ("internal_error", "incomplete_line")]
        # One result per accepted grasp in the log, none for anything else.
        accepted = [a["id"] for c in clients for a in c.acks if a["accepted"] and a.get("op") in ("click", "grasp")]
        assert wait(lambda: len(h.of("result")) >= len(accepted), 60), "results missing from the log"
        logged = [r["id"] for r in h.of("result")]
        assert sorted(logged) == sorted(accepted)
        # A connection that stayed open got the result of each of its grasps before it closed.
        for client in clients:
            received = {r["id"] for r in client.results}
            assert client.accepted_here <= received
            assert len(received) == len(client.results)  # never twice

        # Still serving, and nothing left behind.
        status = ask(server.address, b"status")
        assert status["accepted"] and status["state"]["running"] is None and status["state"]["queued"] == []
        assert wait(lambda: server.connections == 0, 10)
        assert threading.active_count() <= threads_before
        assert len(os.listdir("/proc/self/fd")) <= fds_before
        assert rss_bytes() - rss_before < 200 * 2**20
        summary = {"lines": sum(c.sent for c in clients), "connections": sum(c.connections for c in clients),
                   "accepted_grasps": len(accepted), "results": len(logged),
                   "results_by_reason": _count(r["reason"] or "success" for r in h.of("result")),
                   "pre-empted_while_moving": len([e for e in h.of("stage", status="invalid") if e["kind"] == "execute"]),
                   "wall_s": round(time.monotonic() - started, 1)}
        print(f"\nsoak: {json.dumps(summary)}")
    finally:
        h.runner.interrupt(0)
        loop.join(timeout=30)
        server.close()
    assert not loop.is_alive()


def ask(address, line: bytes) -> dict:
    """One line on a connection of its own: its ack."""
    with socket.create_connection(address, timeout=60) as sock, sock.makefile("rb") as stream:
        sock.sendall(line + b"\n")
        return json.loads(stream.readline())


def wait(condition, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and not condition():
        time.sleep(0.05)
    return condition()


def _count(items) -> dict:
    counts: dict = {}
    for item in items:
        counts[item] = counts.get(item, 0) + 1
    return counts

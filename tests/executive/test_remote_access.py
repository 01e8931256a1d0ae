"""TCP clients on a real runner and sim stack: the token, the connection cap, the idle timeout, cut-off lines,
quit after a grasp, and one thread for every connection."""
from __future__ import annotations

import json
import socket
import threading
import time

import pytest

from executive.channels import TcpServer, is_loopback, read_token_file
from executive.errors import UserError

TOKEN = b"s3cret-token-of-32-characters-xx"


class Client:
    def __init__(self, address, timeout: float = 60.0):
        self.sock = socket.create_connection(address, timeout=timeout)
        self.stream = self.sock.makefile("rb")

    def send(self, data: bytes) -> None:
        self.sock.sendall(data)

    def line(self, text: str) -> None:
        self.send(text.encode() + b"\n")

    def read(self) -> dict | None:
        """The next event, None once the server closed the connection."""
        line = self.stream.readline()
        return json.loads(line) if line else None

    def read_all(self) -> list[dict]:
        events = []
        while (event := self.read()) is not None:
            events.append(event)
        return events

    def close(self) -> None:
        self.stream.close()
        self.sock.close()


@pytest.fixture
def serve(serving):
    """serve(**server_options) -> (harness, server), the runner looping in a thread until the test ends."""
    return lambda **options: serving(lambda runner: TcpServer(runner, "127.0.0.1", 0, **options).start())


def wait_for(condition, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.02)
    return condition()


def test_with_a_token_only_a_client_that_sends_it_first_is_served(serve):
    h, server = serve(token=TOKEN)
    silent = Client(server.address)
    silent.line("status")  # no auth line first
    refused = silent.read()
    assert refused == {"event": "ack", "accepted": False, "op": "auth", "reason": "unauthorized",
                       "message": "this executive needs a token: send 'auth TOKEN' as the first line"}
    assert silent.read() is None  # and closed

    wrong = Client(server.address)
    wrong.line("auth " + "x" * len(TOKEN))
    assert wrong.read()["message"] == "wrong token" and wrong.read() is None

    good = Client(server.address)
    good.line(json.dumps({"op": "auth", "token": TOKEN.decode()}))
    assert good.read() == {"event": "ack", "accepted": True, "op": "auth"}
    good.line("status")
    status = good.read()
    assert status["accepted"] and status["op"] == "status"
    # Neither the refused lines nor the token reach the event log.
    assert not [e for e in h.events if e["event"] == "ack" and e.get("op") == "auth"]
    assert all(TOKEN.decode() not in json.dumps(e) for e in h.events)
    good.close()


def test_more_clients_than_the_cap_are_refused_with_a_reason_and_served_again_when_one_leaves(serve):
    _, server = serve(max_clients=2)
    first, second = Client(server.address), Client(server.address)
    assert wait_for(lambda: server.connections == 2)
    third = Client(server.address)
    assert third.read() == {"event": "connection", "status": "refused", "reason": "too_many_clients",
                            "message": "the executive serves at most 2 clients at once; try again later"}
    assert third.read() is None
    first.close()
    assert wait_for(lambda: server.connections == 1)
    fourth = Client(server.address)
    fourth.line("status")
    assert fourth.read()["op"] == "status"
    for client in (second, third, fourth):
        client.close()


def test_a_silent_client_is_closed_after_the_idle_timeout(serve):
    _, server = serve(idle_timeout_s=0.5)
    client = Client(server.address)
    started = time.monotonic()
    notice = client.read()
    assert notice["event"] == "connection" and notice["reason"] == "idle_timeout"
    assert client.read() is None and 0.4 < time.monotonic() - started < 5.0
    assert wait_for(lambda: server.connections == 0)


def test_a_line_cut_off_by_the_closing_client_is_refused_not_run(serve):
    h, server = serve()
    click = h.click_on()
    client = Client(server.address)
    client.send(click[:-2].encode())  # "click 300 2" of "click 300 240": no newline, then the client is done
    client.sock.shutdown(socket.SHUT_WR)
    (refusal,) = client.read_all()
    assert refusal["accepted"] is False and refusal["reason"] == "incomplete_line"
    assert refusal["line"] == click[:-2]
    assert not h.of("cycle") and h.stack.instructions.idle


def test_a_grasp_then_quit_gets_its_result_before_the_connection_closes(serve):
    h, server = serve()
    client = Client(server.address, timeout=300)
    client.line(h.click_on())
    client.line("quit")
    client.line("status")  # after quit: answered, not run
    events = client.read_all()  # until the server closes the connection
    assert [e["event"] for e in events] == ["ack", "ack", "ack", "result"]
    assert events[1]["op"] == "quit"
    assert events[2]["accepted"] is False and events[2]["reason"] == "after_quit"
    assert events[3]["id"] == events[0]["id"] and events[3]["success"], events[3]


def test_every_connection_is_served_by_the_one_server_thread(serve):
    _, server = serve(max_clients=40)
    before = threading.active_count()
    clients = [Client(server.address) for _ in range(40)]
    assert wait_for(lambda: server.connections == 40)
    assert threading.active_count() == before
    for client in clients:
        client.line("status")
    assert all(client.read()["op"] == "status" for client in clients)
    for client in clients:
        client.close()
    assert wait_for(lambda: server.connections == 0)


def test_only_loopback_counts_as_local_and_a_token_file_must_hold_a_real_secret(tmp_path):
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost") and is_loopback("127.8.0.1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.0.2.7") and not is_loopback("robot-pc")
    short = tmp_path / "short"
    short.write_text("abc\n")
    with pytest.raises(UserError, match="at least 16"):
        read_token_file(short)
    good = tmp_path / "token"
    good.write_text(TOKEN.decode() + "\n")
    assert read_token_file(good) == TOKEN
    with pytest.raises(UserError, match="cannot read"):
        read_token_file(tmp_path / "missing")

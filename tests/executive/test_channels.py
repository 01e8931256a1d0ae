"""Channels end to end: `executive run` on stdin (EOF, quit, SIGTERM) and several TCP clients at once."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading

import numpy as np
import pytest

from executive.channels import TcpServer, parse_listen
from tests.executive.conftest import CAMERA_SIZE, REFERENCE_WEIGHTS

EXECUTIVE = [sys.executable, "-m", "executive.cli"]


def click_for(scene: str, seed: int, index: int = 0) -> str:
    from hardware.sim import SimWorkcell

    with SimWorkcell(scene=scene, seed=seed, camera_size=CAMERA_SIZE) as sim:
        u, v = np.median(sim.visible_pixels(sim.objects[index]), axis=0).astype(int)
    return f"click {u} {v}"


def run_args(*extra: str) -> list[str]:
    return [*EXECUTIVE, "run", "--weights", str(REFERENCE_WEIGHTS), "--camera-size", *map(str, CAMERA_SIZE),
            "--scene", "single", "--seed", "2", *extra]


@pytest.fixture
def reference_weights():
    if not REFERENCE_WEIGHTS.is_file():
        pytest.skip(f"reference grasp network weights absent at {REFERENCE_WEIGHTS}")


def test_stdin_cycle_then_quit_exits_0_with_events_file_and_image(tmp_path, reference_weights):
    events, images = tmp_path / "events.jsonl", tmp_path / "images"
    click = click_for("single", 2)
    done = subprocess.run(
        run_args("--events", str(events), "--save-images", str(images)),
        input=f"{click}\nstatus\nquit\n", capture_output=True, text=True, timeout=300,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert done.returncode == 0, done.stderr
    replies = [json.loads(line) for line in done.stdout.splitlines()]  # stdout is nothing but JSON lines
    assert [r["event"] for r in replies] == ["ack", "ack", "ack", "result"]
    assert [r.get("op") for r in replies[:3]] == ["click", "status", "quit"]
    log = [json.loads(line) for line in events.read_text().splitlines()]
    results = [e for e in log if e["event"] == "result"]
    assert len(results) == 1 and results[0]["success"], results
    stages = [e for e in log if e["event"] == "stage"]
    assert stages and all({"id", "stage", "status"} <= set(e) for e in stages)
    assert all("duration_ms" in e for e in stages if e["status"] != "running")
    assert (images / "cycle_0001.png").is_file() and results[0]["image"] == str(images / "cycle_0001.png")


def test_end_of_input_finishes_the_cycle_and_sigterm_stops_at_once(reference_weights):
    click = click_for("single", 2)
    eof = subprocess.run(run_args(), input=f"{click}\n", capture_output=True, text=True, timeout=300)
    assert eof.returncode == 0, eof.stderr
    assert [json.loads(line)["event"] for line in eof.stdout.splitlines()].count("result") == 1

    # At the slowest tick rate allowed (one tick a second of robot time) a signal is still acted on at once.
    process = subprocess.Popen(run_args("--tick-hz", "1"), stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    try:
        process.stdin.write(f"{click}\n")
        process.stdin.flush()
        for line in process.stdout:
            event = json.loads(line)
            if event["event"] == "stage" and event["stage"] == "Pick" and event["status"] == "running":
                break
        process.send_signal(signal.SIGTERM)
        rest = [json.loads(line) for line in process.stdout]
        assert process.wait(timeout=5) == 128 + signal.SIGTERM  # not a speed figure: a hang would take forever
    finally:
        if process.poll() is None:
            process.kill()
    results = [e for e in rest if e["event"] == "result"]
    assert len(results) == 1 and results[0]["reason"] == "interrupted"


def test_parse_listen_defaults_to_loopback():
    assert parse_listen("7000") == ("127.0.0.1", 7000)
    assert parse_listen("0.0.0.0:7001") == ("0.0.0.0", 7001)


class LineClient:
    def __init__(self, address):
        self.sock = socket.create_connection(address, timeout=120)
        self.stream = self.sock.makefile("r")

    def send(self, line: str) -> None:
        self.sock.sendall((line + "\n").encode())

    def read(self) -> dict:
        line = self.stream.readline()
        assert line, "connection closed"
        return json.loads(line)

    def read_until(self, predicate) -> list[dict]:
        seen = []
        while not seen or not predicate(seen[-1]):
            seen.append(self.read())
        return seen


def test_tcp_clients_get_their_own_replies_and_subscribers_every_event(make_harness):
    h = make_harness()
    click = h.click_on()
    server = TcpServer(h.runner, "127.0.0.1", 0).start()
    assert server.address[0] == "127.0.0.1"
    loop = threading.Thread(target=h.runner.run, daemon=True)
    loop.start()
    a, b = LineClient(server.address), LineClient(server.address)
    try:
        a.send("subscribe")
        assert a.read()["op"] == "subscribe"
        b.send("grasp unicorn")
        rejected = b.read()
        assert rejected["accepted"] is False and rejected["reason"] == "unknown_category"
        b.send(click)
        accepted = b.read()
        assert accepted["accepted"] and accepted["op"] == "click"
        # b gets its result and nothing else; a (subscribed) sees b's acks, the stages and the result.
        b_events = b.read_until(lambda e: e["event"] == "result")
        assert [e["event"] for e in b_events] == ["result"] and b_events[0]["id"] == accepted["id"]
        a_events = a.read_until(lambda e: e["event"] == "result")
        kinds = {e["event"] for e in a_events}
        assert {"ack", "stage", "result"} <= kinds
        b.send("quit")
        assert b.read()["op"] == "quit"
        assert b.stream.readline() == ""  # quit closes only that client
        a.send("status")
        assert a.read_until(lambda e: e.get("op") == "status")[-1]["accepted"]
    finally:
        h.runner.interrupt(0)
        loop.join(timeout=30)
        server.close()
        a.sock.close()
        b.sock.close()
    assert not loop.is_alive()


def test_line_reader_cuts_an_over_long_line_and_keeps_the_rest():
    from executive.channels import LineReader
    from executive.instructions import MAX_LINE_LENGTH

    reader = LineReader()
    data = [b"click 1 ", b"2\r\nstat", b"us\n", b"x" * (MAX_LINE_LENGTH + 50), b"y" * 3000, b"\nquit"]
    lines = [line for chunk in data for line in reader.feed(chunk)]
    assert lines[:2] == [b"click 1 2", b"status"]
    assert len(lines[2]) == MAX_LINE_LENGTH + 1
    assert lines[3:] == []
    assert reader.leftover() == b"quit"  # no newline yet: not a line until the channel says so

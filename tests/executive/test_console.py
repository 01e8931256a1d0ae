"""The operator console (``executive run --ui``) in a real browser: Debian's chromium, headless, driven by
Playwright's Python API (never a browser of Playwright's own), against the executive in a subprocess on the
simulated arm; and, in-process with an aiohttp client, the token rule, the refusal of other sites' pages,
and previews that leave the seeded cycle untouched.

The browser tests skip, saying why, only where /usr/bin/chromium is missing (.ci/run installs it).
"""
from __future__ import annotations

import asyncio
import json
import os
import socket
import subprocess
import threading
from pathlib import Path

import aiohttp
import pytest

from executive.console import Console
from tests.executive.conftest import CAMERA_SIZE
from tests.executive.test_channels import EXECUTIVE, click_for, reference_weights, run_args  # noqa: F401 (a fixture)

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
PAGE_TIMEOUT_MS = 180_000  # a whole cycle on a busy 2-core machine
TOKEN = "console-token-of-32-characters-x"


class Executive:
    """``executive run --ui 127.0.0.1:0`` in a subprocess: its console's URL and every event it logged."""

    def __init__(self, *extra: str):
        self.process = subprocess.Popen(run_args("--ui", "127.0.0.1:0", *extra), stdin=subprocess.PIPE,
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                        env={**os.environ, "OMP_NUM_THREADS": "1"})
        self.stderr: list[str] = []
        self.url = None
        for line in self.process.stderr:
            self.stderr.append(line)
            if "console at " in line:
                self.url = line.split("console at ", 1)[1].split()[0]
                break
        assert self.url, "".join(self.stderr)
        self.events: list[dict] = []
        threading.Thread(target=lambda: self.stderr.extend(self.process.stderr), daemon=True).start()
        self._reader = threading.Thread(target=lambda: self.events.extend(map(json.loads, self.process.stdout)), daemon=True)
        self._reader.start()

    def of(self, kind: str, **match) -> list[dict]:
        return [e for e in list(self.events) if e["event"] == kind and all(e.get(k) == v for k, v in match.items())]

    def close(self) -> int:
        """End of input (like quit): the queued cycles finish and it exits."""
        self.process.stdin.close()
        code = self.process.wait(timeout=120)
        self._reader.join(timeout=10)
        return code


@pytest.fixture
def executive():
    started = []

    def start(*extra: str) -> Executive:
        started.append(Executive(*extra))
        return started[-1]

    yield start
    for run in started:
        if run.process.poll() is None:
            run.process.kill()
            run.process.wait()


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    if not CHROMIUM.exists():
        pytest.skip(f"Debian's chromium is not installed at {CHROMIUM} (apt-get install chromium, as .ci/run does)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        context = playwright.chromium.launch_persistent_context(
            str(tmp_path_factory.mktemp("chromium-profile")), executable_path=str(CHROMIUM), headless=True,
            args=CHROMIUM_ARGS, viewport={"width": 1100, "height": 900})
        yield context
        context.close()


def open_page(browser, url: str):
    page = browser.new_page()
    page.set_default_timeout(PAGE_TIMEOUT_MS)
    page.goto(url)
    page.wait_for_selector("#connection[data-state=connected]")
    return page


def click_pixel(page, u: int, v: int) -> None:
    """Click the displayed image where camera pixel (u, v) is shown, whatever size the page gives it."""
    box = page.locator("#camera").bounding_box()
    page.mouse.click(box["x"] + (u + 0.5) * box["width"] / CAMERA_SIZE[0],
                     box["y"] + (v + 0.5) * box["height"] / CAMERA_SIZE[1])


def overlay_pixels(page, colour: tuple[int, int, int]) -> int:
    """How many canvas pixels have exactly ``colour`` (the plain grey-and-toys scene has none of the overlays' colours)."""
    return page.evaluate("""([r, g, b]) => {
        const canvas = document.getElementById("camera");
        const data = canvas.getContext("2d").getImageData(0, 0, canvas.width, canvas.height).data;
        let count = 0;
        for (let i = 0; i < data.length; i += 4) if (data[i] === r && data[i + 1] === g && data[i + 2] === b) count++;
        return count;
    }""", list(colour))


def test_a_click_on_the_shown_image_grasps_there_with_its_overlay_and_a_second_page_sees_it(browser, executive,
                                                                                           reference_weights):
    run = executive()
    watcher = open_page(browser, run.url)
    page = open_page(browser, run.url)
    assert page.title() == "Grasp executive console"
    assert "banana" in page.locator("#category option").all_inner_texts()
    assert page.locator("#tree li").count() > 20  # the whole tree, one line per node

    # A camera image appears, and while idle it is renewed at least twice a second.
    page.wait_for_function("consoleState.captures.filter((c) => c.source === 'idle').length >= 6")
    idle = [c["captured_ms"] for c in page.evaluate("consoleState.captures") if c["source"] == "idle"]
    intervals = sorted(b - a for a, b in zip(idle, idle[1:]))
    assert intervals[len(intervals) // 2] <= 500, intervals

    u, v = map(int, click_for("single", 2).split()[1:])
    assert page.locator("#camera").bounding_box()["width"] > 1.5 * CAMERA_SIZE[0]  # shown larger than the camera's pixels
    click_pixel(page, u, v)
    ack = page.locator("#acks li.accepted", has_text="click").first
    ack.wait_for()
    assert f"click {u} {v}" in ack.inner_text()
    (logged,) = run.of("ack", op="click")
    assert (logged["u"], logged["v"], logged["accepted"]) == (u, v, True)

    page.locator("#results li.success").wait_for()
    (result,) = run.of("result")
    assert result["success"] and result["id"] == logged["id"], result
    overlay = page.evaluate("consoleState.overlay")
    assert len(overlay["outline"]) >= 3 and overlay["raw"]["u"] == result["raw_grasp"]["pixels"]["u"]
    assert overlay_pixels(page, (0xE5, 0x39, 0x35)) > 20  # the raw grasp, red
    if result["corrected_grasp"] is not None:
        assert overlay_pixels(page, (0x1E, 0x88, 0xE5)) > 20  # the corrected grasp, blue
    assert overlay_pixels(page, (0x00, 0xC8, 0x53)) > 20  # the mask's outline, green
    assert page.evaluate("consoleState.stages.map((s) => s.stage)")[:2] == ["OpenGripper", "ClearView"]

    # The other page saw the first one's instruction, its ack and its result.
    watcher.locator("#results li.success").wait_for()
    assert f"click {u} {v}" in watcher.locator("#acks li.accepted", has_text="click").first.inner_text()

    # The picker names the category; the detector's box is drawn once SelectTarget has used it.
    page.select_option("#category", "banana")
    page.click("#grasp")
    page.locator("#acks li.accepted", has_text="grasp banana").wait_for()
    page.wait_for_function("document.querySelectorAll('#results li').length === 2")
    (named,) = run.of("ack", op="grasp")
    selected = run.of("stage", stage="SelectTarget", id=named["id"])[-1]  # its end event
    assert page.evaluate("consoleState.overlay.box") == selected["target"]["detection"]["box"]
    assert overlay_pixels(page, (0xFF, 0xB3, 0x00)) > 20  # the detector's box, amber
    assert run.close() == 0


def test_cancel_and_stop_on_the_page_end_a_running_cycle_and_stop_halts_the_arm_within_one_tick(browser, executive,
                                                                                                 reference_weights):
    run = executive("--realtime")  # the cycle takes robot time on the wall clock: there is time to press
    page = open_page(browser, run.url)
    u, v = map(int, click_for("single", 2).split()[1:])

    click_pixel(page, u, v)
    page.wait_for_function("consoleState.stages.length > 0")
    page.click("#cancel")
    page.locator("#results li.failure", has_text="cancelled").wait_for()

    click_pixel(page, u, v)
    page.wait_for_function("consoleState.stages.some((s) => s.stage === 'Pick' && s.status === 'running')")
    page.click("#stop")
    page.locator("#results li.failure", has_text="stopped").wait_for()
    assert run.close() == 0
    (stop,) = run.of("ack", op="stop")
    (second,) = run.of("ack", op="click", queued=0)[1:]
    assert stop["cancels"] == [second["id"]]
    (halted,) = run.of("stage", id=second["id"], stage="Pick", status="invalid")
    assert 0 <= halted["t"] - stop["t"] <= 1 / 30 + 1e-6  # pre-empted in the tick after the stop, at the latest


@pytest.mark.parametrize("value, says", [
    ("127.0.0.1:notaport", "--ui '127.0.0.1:notaport': expected [HOST:]PORT"),
    ("70000", "--ui '70000': port must be 0..65535"),
    ("0.0.0.0:0", "--ui 0.0.0.0:0 lets other machines drive the arm"),
])
def test_a_malformed_ui_value_is_one_line_and_exit_2(value, says):
    done = subprocess.run([*EXECUTIVE, "run", "--ui", value], capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert done.returncode == 2 and done.stdout == ""
    (line,) = done.stderr.splitlines()
    assert says in line, line


def test_a_ui_port_in_use_is_one_line_and_exit_2():
    with socket.create_server(("127.0.0.1", 0)) as taken:
        port = taken.getsockname()[1]
        done = subprocess.run([*EXECUTIVE, "run", "--ui", f"127.0.0.1:{port}"], capture_output=True, text=True,
                              timeout=120, stdin=subprocess.DEVNULL)
    assert done.returncode == 2 and done.stdout == ""
    (line,) = done.stderr.splitlines()
    assert f"--ui 127.0.0.1:{port}: cannot listen" in line and "another port" in line, line


@pytest.fixture
def serve_console(serving):
    """serve_console(**console_options) -> (harness, console), the runner looping in a thread until the test ends."""
    return lambda **options: serving(lambda runner: Console(runner, **options).start())


def in_thread(coroutine):
    """Run an aiohttp client coroutine to its end in its own thread (Playwright's loop may run in this one)."""
    outcome = []
    thread = threading.Thread(target=lambda: outcome.append(asyncio.run(coroutine)))
    thread.start()
    thread.join(timeout=180)
    assert outcome, "the client did not finish within 180 s"
    return outcome[0]


async def page_session(url: str, first_line: str, until=lambda event: event.get("op") == "status") -> list[dict]:
    """A page's websocket that sends ``first_line`` then ``status``: the JSON messages it got until one
    satisfies ``until`` (the status ack), or until the console closed it; binary frames are counted under
    ``frames`` in the first message."""
    got, frames = [], 0
    async with aiohttp.ClientSession() as client, client.ws_connect(url) as websocket:
        await websocket.send_str(first_line)
        await websocket.send_str("status")
        async for message in websocket:
            if message.type == aiohttp.WSMsgType.BINARY:
                frames += 1
            elif message.type == aiohttp.WSMsgType.TEXT:
                got.append(json.loads(message.data))
                if until(got[-1]):
                    break
    return [{**got[0], "frames": frames}, *got[1:]]


def test_with_a_token_a_page_must_send_it_first(serve_console):
    h, console = serve_console(token=TOKEN.encode())
    url = f"ws://127.0.0.1:{console.address[1]}/socket"
    refused = in_thread(page_session(url, "status"))
    assert refused[0]["event"] == "console" and refused[0]["auth_required"]
    assert refused[1:] == [{"event": "ack", "accepted": False, "op": "auth", "reason": "unauthorized",
                            "message": "this executive needs a token: send 'auth TOKEN' as the first line"}]
    served = in_thread(page_session(url, f"auth {TOKEN}"))
    assert served[1] == {"event": "ack", "accepted": True, "op": "auth"}
    assert served[-1]["accepted"] and served[-1]["state"]["running"] is None
    assert not any(TOKEN in json.dumps(event) for event in h.events)  # the token never reaches the event log


def test_another_site_in_the_browser_cannot_drive_the_arm(serve_console):
    h, console = serve_console()
    port = console.address[1]

    async def attempts() -> list[int]:
        async with aiohttp.ClientSession() as client:
            statuses = []
            try:  # a page of another site opening the console's websocket
                await client.ws_connect(f"ws://127.0.0.1:{port}/socket", origin="http://elsewhere.example")
            except aiohttp.WSServerHandshakeError as refused:
                statuses.append(refused.status)
            # a site whose name was pointed at 127.0.0.1 (DNS rebinding): its requests name its own host
            async with client.get(f"http://127.0.0.1:{port}/", headers={"Host": f"rebound.example:{port}"}) as page:
                statuses.append(page.status)
            async with client.get(f"http://127.0.0.1:{port}/") as page:
                statuses.append(page.status)
            return statuses

    assert in_thread(attempts()) == [403, 403, 200]
    assert not h.of("ack")  # nothing reached the runner


def test_previews_between_ticks_neither_step_the_physics_nor_draw_the_cameras_noise(serve_console):
    """What a watched cycle perceives is what an unwatched one would: the idle previews leave the simulation's
    clock and the seeded depth noise of the cycle's own frames as they were; the cycle then runs from the page."""
    h, console = serve_console()
    camera = h.sim.camera
    click = h.click_on(0)  # pybullet on this thread while no page is open: the runner's thread leaves it alone then

    def simulation_state() -> dict:
        return {"noise": json.dumps(camera._rng.bit_generator.state), "steps": h.sim.world.steps}

    async def watch_then_click() -> tuple[int, dict, dict, dict]:
        frames, first, untouched = 0, None, None
        async with aiohttp.ClientSession() as client, client.ws_connect(f"ws://127.0.0.1:{console.address[1]}/socket") as websocket:
            await websocket.send_str("subscribe")
            async for message in websocket:
                if message.type == aiohttp.WSMsgType.BINARY:
                    frames += 1
                    # From the first preview on (the runner's setup in its thread, which steps the world, is over):
                    # two more previews rendered between ticks, before any cycle.
                    if frames == 1:
                        first = simulation_state()
                    if frames == 3:
                        untouched = simulation_state()
                        await websocket.send_str(click)
                elif json.loads(message.data)["event"] == "result":
                    return frames, first, untouched, json.loads(message.data)

    frames, first, untouched, result = in_thread(watch_then_click())
    assert untouched == first
    assert frames >= 4 and result["success"], result  # the previews, then the cycle's own perception frame

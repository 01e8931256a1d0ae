"""The operator console's figures: frame latency to the screen, the page's weight, and a screenshot.

Runs ``executive run --ui 127.0.0.1:0`` on the default scene (640x480 camera, shipped weights) with
``--realtime`` (a cycle takes its robot time on the wall clock, as an operator watches it), opens the console
in headless Debian chromium through Playwright, and:

- latency: for every frame the page shows, the browser's ``Date.now()`` once the JPEG is decoded and drawn
  minus the capture time in the frame's header (the same machine's clock): idle previews over
  ``--idle-frames`` frames, and the cycle's perception frames over ``--cycles`` clicks, one on each object in turn;
- the idle previews' median interval (capture to capture);
- weight: the bytes of the page's HTML, JavaScript and CSS as served;
- screenshot (``--screenshot``): the page while the first cycle's Pick stage runs, its overlays drawn.

    .venv/bin/python benchmarks/console_figures.py [--idle-frames 60] [--cycles 3] [--screenshot docs/img/console.png]
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import urllib.request
from pathlib import Path

import numpy as np

CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
PAGE_FILES = ("", "console.js", "console.css")


def object_pixels() -> list[tuple[int, int]]:
    """The middle of each object's visible pixels in the default scene as it starts (one object per cycle)."""
    from executive.defaults import DEFAULT_SCENE, DEFAULT_SEED
    from hardware.sim import SimWorkcell

    with SimWorkcell(scene=DEFAULT_SCENE, seed=DEFAULT_SEED) as sim:
        return [tuple(int(x) for x in np.median(sim.visible_pixels(obj), axis=0)) for obj in sim.objects]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--idle-frames", type=int, default=60)
    parser.add_argument("--cycles", type=int, default=3)
    parser.add_argument("--screenshot", type=Path)
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    process = subprocess.Popen([sys.executable, "-m", "executive.cli", "run", "--realtime", "--ui", "127.0.0.1:0"],
                               stdin=subprocess.PIPE, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        url = next(line.split("console at ", 1)[1].split()[0] for line in process.stderr if "console at " in line)
        weight = {name or "index.html": len(urllib.request.urlopen(url + name).read()) for name in PAGE_FILES}
        targets = object_pixels()
        with sync_playwright() as playwright, tempfile.TemporaryDirectory() as profile:
            context = playwright.chromium.launch_persistent_context(
                profile, executable_path="/usr/bin/chromium", headless=True, args=CHROMIUM_ARGS,
                viewport={"width": 1280, "height": 960})
            page = context.new_page()
            page.set_default_timeout(300_000)
            page.goto(url)
            page.wait_for_function(f"consoleState.captures.length >= {args.idle_frames}")
            for cycle in range(args.cycles):
                u, v = targets[cycle % len(targets)]
                box = page.locator("#camera").bounding_box()
                page.mouse.click(box["x"] + (u + 0.5) * box["width"] / 640, box["y"] + (v + 0.5) * box["height"] / 480)
                if cycle == 0 and args.screenshot is not None:
                    page.wait_for_function("consoleState.stages.some((s) => s.stage === 'Pick' && s.status === 'running')")
                    args.screenshot.parent.mkdir(parents=True, exist_ok=True)
                    page.screenshot(path=str(args.screenshot))
                page.wait_for_function(f"document.querySelectorAll('#results li').length >= {cycle + 1}")
            shown = page.evaluate("consoleState.captures.map((c, i) => [c.source, consoleState.frameLatenciesMs[i], c.captured_ms])")
            results = page.locator("#results li").all_inner_texts()
            context.close()
    finally:
        process.stdin.close()
        process.wait(timeout=120)

    def figure(source: str) -> dict:
        samples = [ms for kind, ms, _ in shown if kind == source]
        return {"median_ms": round(statistics.median(samples), 1), "p90_ms": round(float(np.percentile(samples, 90)), 1),
                "n": len(samples)} if samples else {"n": 0}

    idle_captures = [at for kind, _, at in shown if kind == "idle"]
    idle_interval_ms = statistics.median(np.diff(idle_captures)) if len(idle_captures) > 1 else None
    print(json.dumps({"frame_to_screen": {"idle": figure("idle"), "perceive": figure("perceive")},
                      "idle_interval_ms": idle_interval_ms,
                      "page_bytes": {**weight, "total": sum(weight.values())}, "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""`executive run --gui` under a virtual display (Xvfb): stdout stays the JSON event stream, though pybullet's
GUI prints onto it from C; without a display the command says so in one line."""
from __future__ import annotations

import json
import os
import shutil
import subprocess

import pytest

from tests.executive.test_channels import click_for, run_args


@pytest.mark.skipif(shutil.which("xvfb-run") is None, reason="xvfb-run is not installed (.ci/run installs it)")
def test_with_the_gui_stdout_holds_only_events(reference_weights):
    click = click_for("single", 2)
    done = subprocess.run(["xvfb-run", "-a", "-s", "-screen 0 1024x768x24", *run_args("--gui")],
                          input=f"{click}\nquit\n", capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    events = [json.loads(line) for line in done.stdout.splitlines()]  # every line is JSON
    assert [e["event"] for e in events].count("result") == 1
    assert "startThreads" in done.stderr  # pybullet's own chatter went to stderr


def test_without_a_display_the_gui_is_refused_in_one_line():
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    done = subprocess.run(run_args("--gui"), input="quit\n", capture_output=True, text=True, timeout=120, env=env)
    assert done.returncode == 2
    assert done.stderr.splitlines() == [
        "executive run: error: --gui needs a display (DISPLAY is not set): run without --gui, or under xvfb-run"]


@pytest.fixture
def reference_weights():
    from tests.executive.conftest import REFERENCE_WEIGHTS

    if not REFERENCE_WEIGHTS.is_file():
        pytest.skip(f"reference grasp network weights absent at {REFERENCE_WEIGHTS}")

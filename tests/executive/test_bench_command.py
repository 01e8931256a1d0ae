"""``executive bench --frames 5 --json`` prints one valid JSON object with every module of the Table-8 shape."""
import json
import subprocess
import sys


def _is_latency(figure) -> bool:
    return 0 < figure["median_ms"] <= figure["p90_ms"]


def test_bench_json_has_every_module():
    done = subprocess.run([sys.executable, "-m", "executive.cli", "bench", "--frames", "5", "--json"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    figures = json.loads(done.stdout)
    click, category = figures["perception"]["click"], figures["perception"]["category"]
    for step in ("preprocess", "network", "postprocess", "segmentation", "selection", "correction", "lift", "total"):
        assert _is_latency(click[step]) and _is_latency(category[step]), step
    for step in ("detection", "shapes"):
        assert step not in click and _is_latency(category[step]), step
    assert click["frames"] == 5 and category["frames"] + sum(category["failed_frames"].values()) == 5
    assert _is_latency(figures["plan"]["plan"]) and figures["plan"]["ik"]["n"] == 1000
    assert 0.0 <= figures["plan"]["ik_success_rate"] <= 1.0
    assert _is_latency(figures["tick"]["tick_overhead"]) and _is_latency(figures["tick"]["instruction_to_first_motion"])
    assert _is_latency(figures["sim"]["render_640x480_ms"])
    assert figures["peak_memory_mb"] > 50


def test_bench_of_the_randomised_world_times_frames_of_its_scenes():
    done = subprocess.run([sys.executable, "-m", "executive.cli", "bench", "perception", "--world", "randomised",
                           "--frames", "4", "--json"], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    perception = json.loads(done.stdout)["perception"]
    for mode in ("click", "category"):
        figures = perception[mode]
        assert figures["scene"].startswith("randomised world") and "default scene" not in figures["scene"]
        assert figures["frames"] + sum(figures["failed_frames"].values()) == 4
    assert _is_latency(perception["click"]["total"]) and _is_latency(perception["click"]["segmentation"])


def test_bench_rejects_too_few_frames():
    done = subprocess.run([sys.executable, "-m", "executive.cli", "bench", "perception", "--frames", "1"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "--frames" in done.stderr

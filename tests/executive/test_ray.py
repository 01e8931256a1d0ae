"""--ray on a local cluster: eval's trials give the process pool's results trial for trial, --resume runs only
the missing ones there too, a killed worker's trial runs again, without Ray the command says how to install
it; a data set's shards as Ray tasks, then merged, are the files one process writes."""
from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from pathlib import Path

import pytest

from tests.executive.test_evaluation import WEIGHTS

pytestmark = pytest.mark.skipif(WEIGHTS is not None and not WEIGHTS.is_file(), reason="no grasp network weights available")

# Two corrected single-scene trials: enough for two actors to share, cheap enough for the test command.
EVAL = ["eval", "--scenes", "single", "--modes", "click", "--categories", "box", "--trials", "2", "--only-corrected"]
WEIGHT_ARGS = [] if WEIGHTS is None else ["--weights", str(WEIGHTS)]


def _journal(out: Path) -> dict[str, dict]:
    """The journal's trials by spec, less their wall-clock stage timings (which differ between any two runs)."""
    records = {}
    for line in (out / "trials.jsonl").read_text().splitlines():
        record = json.loads(line)
        record.pop("timings_ms")
        records[json.dumps(record["spec"], sort_keys=True)] = record
    return records


def _eval(out: Path, *extra: str) -> int:
    from executive.cli import main

    return main([*EVAL, *WEIGHT_ARGS, "--out", str(out), *extra])


@pytest.fixture(scope="module")
def pool_journal(tmp_path_factory):
    out = tmp_path_factory.mktemp("pool")
    assert _eval(out, "--workers", "1") == 0
    return _journal(out)


def test_ray_gives_the_process_pools_results_trial_for_trial(tmp_path, pool_journal):
    pytest.importorskip("ray")
    assert _eval(tmp_path, "--ray", "local", "--workers", "2") == 0
    assert _journal(tmp_path) == pool_journal
    assert len(pool_journal) == 2 and all(r["attempts"] >= 1 for r in pool_journal.values())
    meta = json.loads((tmp_path / "results.json").read_text())["meta"]
    assert meta["ray"] == "local" and meta["workers"] == 2


def test_resume_on_ray_runs_only_the_trials_the_journal_lacks(tmp_path, pool_journal):
    pytest.importorskip("ray")
    first, second = pool_journal.values()
    # Marked so that a rerun of it would show: no real trial fails with this reason.
    kept = {**first, "success": False, "reason": "kept_from_the_journal", "timings_ms": {}}
    (tmp_path / "trials.jsonl").write_text(json.dumps(kept) + "\n")
    assert _eval(tmp_path, "--ray", "local", "--workers", "1", "--resume") == 0
    journal = _journal(tmp_path)
    assert list(journal.values()) == [{**first, "success": False, "reason": "kept_from_the_journal"}, second]
    assert json.loads((tmp_path / "results.json").read_text())["meta"]["resumed_trials"] == 1


def _descendants_named(title: str) -> list[int]:
    """The pids of this process's descendants whose command line starts with ``title`` (Ray's process titles)."""
    parents, titles = {}, {}
    for entry in Path("/proc").iterdir():
        try:
            parents[int(entry.name)] = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            titles[int(entry.name)] = (entry / "cmdline").read_bytes().split(b"\0")[0].decode(errors="replace")
        except (ValueError, OSError, IndexError):
            continue
    mine = []
    for pid, name in titles.items():
        ancestor = parents.get(pid)
        while ancestor and ancestor != os.getpid():
            ancestor = parents.get(ancestor)
        if ancestor == os.getpid() and name.startswith(title):
            mine.append(pid)
    return mine


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="finds Ray's worker processes in /proc")
def test_a_trial_whose_worker_is_killed_runs_again_on_a_restarted_actor(tmp_path, pool_journal, monkeypatch):
    pytest.importorskip("ray")
    import executive.evaluation as evaluation

    killed = []

    def kill_the_worker_while_it_runs_the_next_trial():
        time.sleep(1.0)  # the second trial has started: a trial takes seconds
        for pid in _descendants_named("ray::TrialWorker"):
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)

    real_bar = evaluation.progress_bar

    def progress_bar(done, total, result, *args):
        if done == 1:
            threading.Thread(target=kill_the_worker_while_it_runs_the_next_trial, daemon=True).start()
        real_bar(done, total, result, *args)

    monkeypatch.setattr(evaluation, "progress_bar", progress_bar)
    assert _eval(tmp_path, "--ray", "local", "--workers", "1") == 0
    assert killed
    assert _journal(tmp_path) == pool_journal


def test_without_ray_the_command_says_how_to_install_it_and_touches_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError, as where it is not installed
    out = tmp_path / "out"
    assert _eval(out, "--ray", "local") == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "pip install -e '.[cluster]'" in line
    assert not out.exists()


def test_data_shards_as_ray_tasks_then_the_merging_pass_write_what_one_process_writes(tmp_path):
    pytest.importorskip("ray")
    from executive.cluster import connected, run_shards
    from perception.training.grasp_data import GeneratorParams, generate_dataset

    params = GeneratorParams(n_train=1, n_val=0, n_test=1, seed=3)
    alone = generate_dataset(tmp_path / "alone", params, log=lambda line: None)
    finished = []
    with connected("local", cpus=2) as ray:
        run_shards(ray, generate_dataset, 2, finished.append, tmp_path / "sharded", params)
    assert finished == [1, 2]
    merged = generate_dataset(tmp_path / "sharded", params, log=lambda line: None)
    assert merged["counts"] == alone["counts"]
    labels = sorted(p.relative_to(tmp_path / "alone") for p in (tmp_path / "alone").rglob("*_grasps.txt"))
    assert len(labels) == 2
    for name in labels:
        assert (tmp_path / "sharded" / name).read_text() == (tmp_path / "alone" / name).read_text()


def test_train_grasp_net_ray_needs_generate_and_no_shard(tmp_path, capsys):
    from executive.cli import main

    assert main(["train-grasp-net", "--data", str(tmp_path), "--generate", "10", "--shard", "0/2", "--ray", "local"]) == 2
    assert main(["train-grasp-net", "--data", str(tmp_path), "--out", str(tmp_path / "w.pt"), "--ray", "local"]) == 2
    assert capsys.readouterr().err.count("--ray renders the shards of --generate N itself") == 2


def test_detector_data_shards_as_ray_tasks_then_the_indexing_pass_give_the_index_one_process_writes(tmp_path):
    pytest.importorskip("ray")
    from executive.cluster import connected, run_shards
    from perception.training.detector_data import RenderConfig, render_dataset

    config = RenderConfig(n_images=3, seed=5, scenes=("single",))
    alone = render_dataset(tmp_path / "alone", config, log=lambda line: None)
    with connected("local", cpus=2) as ray:
        run_shards(ray, render_dataset, 2, lambda done: None, tmp_path / "sharded", config)
    assert not (tmp_path / "sharded" / "dataset.json").exists()  # shards leave the index to the last pass
    assert sorted(p.name for p in (tmp_path / "sharded").glob("partial*.jsonl")) == ["partial.0-of-2.jsonl",
                                                                                   "partial.1-of-2.jsonl"]
    indexed = render_dataset(tmp_path / "sharded", config, log=lambda line: None)
    assert indexed["images"] == alone["images"] and indexed["splits"] == alone["splits"]


def test_train_detector_ray_needs_generate_and_no_shard(tmp_path, capsys):
    from executive.cli import main

    assert main(["train-detector", "--data", str(tmp_path), "--generate", "10", "--shard", "0/2", "--ray", "local"]) == 2
    assert main(["train-detector", "--data", str(tmp_path), "--out", str(tmp_path / "w.pt"), "--ray", "local"]) == 2
    assert capsys.readouterr().err.count("--ray renders the shards of --generate N itself") == 2

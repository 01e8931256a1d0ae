"""executive eval: a two-trial evaluation through the real tree writes every output, and workers do not change results."""
from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from executive.evaluation import click_pixel, run_trials, summarise, trial_specs, write_outputs

REFERENCE = Path(__file__).resolve().parents[2].parent / "shared/models/grconvnet3-cornell-rgbd-ch16.pt"
SHIPPED = Path(__file__).resolve().parents[2] / "perception/weights/grasp_net.pt"
WEIGHTS = None if SHIPPED.is_file() else REFERENCE


def _comparable(result) -> dict:
    data = asdict(result)
    data.pop("timings_ms")  # wall-clock stage timings differ between runs by nature
    return data


def test_click_pixel_is_inside_the_object_and_not_always_its_centroid():
    yy, xx = np.mgrid[0:60, 0:80]
    visible = np.stack([xx[(xx > 20) & (xx < 50) & (yy > 10) & (yy < 40)], yy[(xx > 20) & (xx < 50) & (yy > 10) & (yy < 40)]], 1)
    clicks = {click_pixel(visible, (60, 80), seed) for seed in range(20)}
    assert len(clicks) > 10
    for u, v in clicks:
        assert 24 <= u <= 46 and 14 <= v <= 36  # inside, away from the outline by the click margin


def test_trial_specs_pair_raw_and_corrected_on_the_same_scene():
    specs = trial_specs(("single",), ("click",), ("box", "lemon"), trials=2, seed=0)
    assert len(specs) == 8
    assert [s.index for s in specs] == list(range(8))
    for corrected, raw in zip(specs[0::2], specs[1::2]):
        assert corrected.correction and not raw.correction
        assert corrected.scene_seed == raw.scene_seed and corrected.category == raw.category
    assert len({s.scene_seed for s in specs}) == 4


def test_a_subset_of_categories_repeats_the_full_evaluations_trials():
    from hardware.sim import CATEGORIES

    full = [s for s in trial_specs(("stacked",), ("click",), CATEGORIES, trials=3, seed=0) if s.category == "tape"]
    subset = trial_specs(("stacked",), ("click",), ("tape",), trials=3, seed=0)
    assert [(s.scene_seed, s.click_seed, s.correction) for s in subset] == \
        [(s.scene_seed, s.click_seed, s.correction) for s in full]


@pytest.mark.skipif(WEIGHTS is not None and not WEIGHTS.is_file(), reason="no grasp network weights available")
def test_two_trial_eval_writes_outputs_and_is_identical_for_one_and_two_workers(tmp_path):
    specs = trial_specs(("single",), ("click",), ("box",), trials=1, seed=0)
    one = run_trials(specs, workers=1, weights=WEIGHTS)
    two = run_trials(specs, workers=2, weights=WEIGHTS)
    assert [_comparable(r) for r in one] == [_comparable(r) for r in two]
    corrected, raw = one
    assert corrected.corrections and set(corrected.corrections) <= {"corrected", "angle_kept", "centroid_in_hole"}
    assert raw.corrections == []  # the raw tree has no correction stage
    for r in one:
        assert r.instruction["op"] == "click"
        assert r.success == (r.reason == "")
        if r.success:
            assert r.lifted and r.placed and r.held_s >= 2.0
    table = summarise(one)
    rows = table["single"]["click"]["rows"]
    assert rows[0]["category"] == "box" and rows[0]["corrected"]["trials"] == 1 and rows[0]["raw"]["trials"] == 1
    paths = write_outputs(one, table, tmp_path, {"command": "test"})
    assert {p.name for p in paths} == {"results.json", "results.csv", "success_single_click.png"}
    assert all(p.stat().st_size > 0 for p in paths)
    data = json.loads((tmp_path / "results.json").read_text())
    assert len(data["trials"]) == 2 and data["table"]["single"]["click"]["average"]["corrected"]["trials"] == 1
    assert len((tmp_path / "results.csv").read_text().strip().splitlines()) == 3


def test_a_banana_held_off_centre_stays_in_the_grip_through_the_transfer():
    """A single-scene banana (seed 4004, raw grasp) that slid out of the 1.5 N grip during the transfer
    to the drop zone; the pick now holds with [motion] grip_force (more) once the fingers have stalled."""
    from executive.evaluation import TrialSpec

    spec = TrialSpec(0, "single", "click", "banana", False, 4004, click_seed=4004 * 7)
    (result,) = run_trials([spec], workers=1, weights=WEIGHTS)
    assert result.lifted and result.held_s >= 2.0
    assert result.success, result.reason


def test_a_mug_gripped_by_its_wall_is_lifted_and_carried():
    """A 0.2 kg household mug (tuning seed 0, trial 3) whose 5 mm wall slid up out of the 2 N grip the
    contact solver delivered at 50 iterations, in all three attempts; the hold's solver iterations
    ([physics] hold_solver_iterations) let the 6.25 N grip through."""
    from executive.evaluation import TrialSpec

    spec = TrialSpec(3, "single", "click", "mug", True, 10003, click_seed=70021)
    (result,) = run_trials([spec], workers=1, weights=WEIGHTS)
    assert result.success, result.reason
    assert result.attempts == 1


def test_a_scene_that_cannot_be_built_is_a_failed_trial_not_the_end_of_the_evaluation(monkeypatch):
    import hardware.sim.workcell
    from executive.evaluation import TrialSpec, run_trial
    from hardware.errors import SceneError

    def unbuildable(name, seed, category=None, shape_variants=False):
        raise SceneError(f"scene '{name}' seed {seed}: no stable arrangement in 100 attempts: try another seed")

    monkeypatch.setattr(hardware.sim.workcell, "build_scene_spec", unbuildable)  # what world_scene builds with
    result = run_trial(TrialSpec(0, "stacked", "click", "dinosaur", True, 203018, click_seed=0))
    assert not result.success and result.reason == "scene_error"
    assert "203018" in result.instruction["error"]


def _finished(spec, success: bool):
    from executive.evaluation import TrialResult

    return TrialResult(spec, success, "" if success else "grasp_slipped", success, success, 2.5 if success else 0.0,
                       success, {"op": "click"}, attempts=1, corrections=["corrected"] if spec.correction else [])


def test_the_journal_gives_back_every_whole_line_and_counts_the_damaged_ones(tmp_path):
    from executive.evaluation import append_journal, read_journal

    specs = trial_specs(("single",), ("click",), ("box",), trials=2, seed=0)
    journal = tmp_path / "trials.jsonl"
    for spec in specs[:3]:
        append_journal(journal, _finished(spec, spec.index != 1))
        if spec.index == 0:
            with open(journal, "ab") as f:
                f.write(b'{"spec": \xff\xfe}\n[1, 2]\n')  # a byte that is not UTF-8; a line that is no trial
    with open(journal, "a") as f:
        f.write('{"spec": {"index": 3, "scene"')  # the run was killed while writing
    done, damaged = read_journal(journal)
    assert damaged == 3
    assert list(done) == specs[:3]
    assert [r.success for r in done.values()] == [True, False, True]
    assert done[specs[0]].corrections == ["corrected"]


def test_resume_keeps_the_journals_trials_and_runs_only_the_others(tmp_path):
    from executive.cli import main
    from executive.evaluation import append_journal

    argv = ["eval", "--scenes", "single", "--modes", "click", "--categories", "box", "--trials", "1",
            "--out", str(tmp_path)]
    specs = trial_specs(("single",), ("click",), ("box",), trials=1, seed=0)
    other = trial_specs(("single",), ("click",), ("lemon",), trials=1, seed=0)[0]  # not part of this command
    for spec in (*specs, other):
        append_journal(tmp_path / "trials.jsonl", _finished(spec, spec.correction))
    assert main(argv + ["--resume"]) == 0  # both trials are in the journal: nothing runs
    data = json.loads((tmp_path / "results.json").read_text())
    assert [t["success"] for t in data["trials"]] == [True, False]
    assert data["meta"]["resumed_trials"] == 2
    # The lemon trial is not this run's: not in its results, but kept in the journal for the run it belongs to.
    assert [t["spec"]["category"] for t in data["trials"]] == ["box", "box"]
    journal = [json.loads(line) for line in (tmp_path / "trials.jsonl").read_text().splitlines()]
    assert sorted(t["spec"]["category"] for t in journal) == ["box", "box", "lemon"]


def test_resume_rewrites_the_journal_in_one_step(tmp_path, monkeypatch):
    """A kill while --resume writes the kept trials back leaves the old journal whole, not an emptied one."""
    import executive.evaluation as evaluation
    from executive.cli import main

    specs = trial_specs(("single",), ("click",), ("box",), trials=1, seed=0)
    journal = tmp_path / "trials.jsonl"
    for spec in specs:
        evaluation.append_journal(journal, _finished(spec, spec.correction))
    before = journal.read_bytes()
    real_dumps = evaluation.json.dumps
    written = []

    def killed_midway(obj, *args, **kwargs):
        if written:
            raise KeyboardInterrupt  # the second trial is never written back
        written.append(obj)
        return real_dumps(obj, *args, **kwargs)

    monkeypatch.setattr(evaluation.json, "dumps", killed_midway)
    argv = ["eval", "--scenes", "single", "--modes", "click", "--categories", "box", "--trials", "1",
            "--out", str(tmp_path), "--resume"]
    assert main(argv) == 130
    monkeypatch.undo()
    assert journal.read_bytes() == before
    done, damaged = evaluation.read_journal(journal)
    assert list(done) == specs and damaged == 0


def test_resume_keeps_the_trials_of_a_run_of_other_size_by_their_seeds(tmp_path):
    """A 25-trial run grows into a 50-trial one: a trial's index changes with the run, its seeds do not."""
    from executive.cli import main
    from executive.evaluation import append_journal

    earlier = trial_specs(("single",), ("click",), ("box", "lemon"), trials=1, seed=0)
    for spec in earlier:
        append_journal(tmp_path / "trials.jsonl", _finished(spec, spec.category == "lemon" and spec.correction))
    argv = ["eval", "--scenes", "single", "--modes", "click", "--categories", "lemon", "--trials", "1",
            "--out", str(tmp_path), "--resume"]
    assert main(argv) == 0  # the lemon trials were run as indices 2 and 3: nothing runs
    data = json.loads((tmp_path / "results.json").read_text())
    assert [(t["spec"]["index"], t["spec"]["category"], t["success"]) for t in data["trials"]] == \
        [(0, "lemon", True), (1, "lemon", False)]
    assert data["meta"]["resumed_trials"] == 2


def test_a_randomised_world_trial_keeps_the_plain_trials_seeds_and_is_journalled_apart():
    from executive.evaluation import trial_result

    plain = trial_specs(("single",), ("click",), ("box",), trials=1, seed=0, corrections=(True,))
    varied = trial_specs(("single",), ("click",), ("box",), trials=1, seed=0, corrections=(True,), world="randomised")
    assert [replace_world(s) for s in varied] == plain  # the same seeds: only the world differs
    assert {s.trial for s in plain}.isdisjoint({s.trial for s in varied})  # --resume never mixes them
    (result,) = run_trials(varied, workers=1, weights=WEIGHTS)
    assert result.spec.world == "randomised" and result.reason != "scene_error"
    again = trial_result(json.loads(json.dumps(asdict(result))))
    assert again.spec == result.spec


def replace_world(spec):
    from dataclasses import replace

    return replace(spec, world="plain")


def test_household_objects_are_click_mode_trials_on_seeds_of_their_own(capsys):
    from executive.cli import main
    from hardware.sim import CATEGORIES, FAMILIES

    ten = trial_specs(("single",), ("click",), CATEGORIES, trials=1, seed=0, corrections=(True,))
    household = trial_specs(("single",), ("click",), FAMILIES, trials=1, seed=0, corrections=(True,))
    assert len({s.scene_seed for s in ten} | {s.scene_seed for s in household}) == len(CATEGORIES) + len(FAMILIES)
    assert main(["eval", "--objects", "household", "--trials", "1"]) == 2  # category mode would need a detector class
    assert "click mode only" in capsys.readouterr().err


def test_shape_trials_aim_at_random_shapes_the_grasp_network_never_trained_on():
    from hardware.sim import CATEGORIES, FAMILIES, SHAPE, build_scene_spec
    from perception.training.grasp_data import GeneratorParams, is_held_out, shape_index

    specs = trial_specs(("single", "cluttered"), ("click",), (SHAPE,), trials=3, seed=0, corrections=(True,))
    earlier = trial_specs(("single", "cluttered"), ("click",), CATEGORIES + FAMILIES, trials=3, seed=0, corrections=(True,))
    assert not {s.scene_seed for s in specs} & {s.scene_seed for s in earlier}
    for spec in specs[:4]:
        scene = build_scene_spec(spec.scene, spec.scene_seed, category=SHAPE)
        target = scene.objects[scene.target]
        assert target.category == SHAPE and is_held_out(SHAPE, target.urdf, GeneratorParams())
        assert shape_index(target.urdf) % GeneratorParams().held_out_shape_every == 0


def test_the_eval_commands_object_set_names_are_the_simulations():
    """`executive eval --help` lists the names without starting pybullet; they must be the sets it runs."""
    from executive.commands import eval as eval_command
    from hardware.sim import OBJECT_SETS

    assert eval_command.OBJECT_SETS == tuple(OBJECT_SETS)

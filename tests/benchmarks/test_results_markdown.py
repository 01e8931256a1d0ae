"""benchmarks/results_markdown.py: runs of parts of the table render as one table, a trial given twice is refused."""
from __future__ import annotations

from dataclasses import asdict

import pytest

from executive.evaluation import TrialResult, TrialSpec
from tests.benchmarks import load_script


def _run(correction: bool, successes: list[bool]) -> dict:
    trials = []
    for k, success in enumerate(successes):
        spec = TrialSpec(k, "stacked", "category", "tape", correction, 203000 + k, click_seed=k)
        trials.append(asdict(TrialResult(spec, success, "" if success else "grasp_slipped", success, success,
                                         2.0 if success else 0.0, success, {"op": "grasp"},
                                         detection_correct=k != 0)))
    return {"table": {}, "trials": trials}


def test_a_corrected_only_and_a_raw_only_run_render_as_one_table_with_both_columns():
    module = load_script("results_markdown")
    merged = module.merge([_run(True, [True, True, False, True]), _run(False, [False, True, False, False])])
    row = merged["table"]["stacked"]["category"]["rows"][0]
    assert row["corrected"] == {"trials": 4, "successes": 3, "percent": 75.0}
    assert row["raw"] == {"trials": 4, "successes": 1, "percent": 25.0}
    assert row["detection_percent"] == 75.0  # trial 0 of each run missed the box
    text = module.render(merged)
    assert "| tape | 75.0 (3/4) | 25.0 (1/4) | 75.0 |" in text
    assert "| grasp_slipped | 4 |" in text


def test_a_trial_in_two_results_files_is_refused():
    module = load_script("results_markdown")
    with pytest.raises(SystemExit, match="more than one results file"):
        module.merge([_run(True, [True]), _run(True, [False])])

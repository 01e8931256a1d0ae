"""Render ``executive eval`` results.json files as the Markdown tables of docs/results.md, beside the paper's figures.

A long evaluation may run one scene type per command (``--scenes cluttered``, ...) or one column
(``--only-corrected``, ``--no-correction``): give every results.json (or results.json.gz) and they are
rendered as one table. Trials are seeded per scene, category and trial number, so the
split runs hold the same trials as one run of all scenes.

Usage: python benchmarks/results_markdown.py eval_out/results.json [more/results.json ...] > table.md
"""
from __future__ import annotations

import gzip
import json
import sys

# Han, Li, Li and Chen, real Kinova arm (Tables 5-7): average success % per scene and mode.
PAPER = {
    ("single", "click"): "95.0", ("cluttered", "click"): "92.2 (raw 88.4)", ("stacked", "click"): "89.6 (raw 85.0)",
    ("single", "category"): "94.7", ("cluttered", "category"): "91.7", ("stacked", "category"): "89.2",
}
PAPER_DETECTION = {"single": "98.8", "cluttered": "96.4", "stacked": "92.2"}


def _pct(cell: dict | None) -> str:
    return f"{cell['percent']:.1f} ({cell['successes']}/{cell['trials']})" if cell else "-"


def render(data: dict) -> str:
    lines = []
    summary = ["| scene | mode | corrected % | raw % | detection % | paper (real robot) |", "|---|---|---|---|---|---|"]
    for scene, modes in data["table"].items():
        for mode, entry in modes.items():
            avg = entry["average"]
            det = f"{avg['detection_percent']:.1f}" if "detection_percent" in avg else "-"
            paper_det = f", detection {PAPER_DETECTION[scene]}" if mode == "category" else ""
            summary.append(f"| {scene} | {mode} | {_pct(avg.get('corrected'))} | {_pct(avg.get('raw'))} | {det} | "
                           f"{PAPER[(scene, mode)]}{paper_det} |")
            lines.append(f"\n### {scene} scene, {mode} mode\n")
            header = "| category | corrected % | raw % |" + (" detection % |" if det != "-" else "")
            lines += [header, "|" + "---|" * (header.count("|") - 1)]
            for row in entry["rows"]:
                text = f"| {row['category']} | {_pct(row.get('corrected'))} | {_pct(row.get('raw'))} |"
                if det != "-":
                    text += f" {row.get('detection_percent', float('nan')):.1f} |"
                lines.append(text)
    reasons: dict[str, int] = {}
    for trial in data["trials"]:
        if not trial["success"]:
            reasons[trial["reason"]] = reasons.get(trial["reason"], 0) + 1
    failure_lines = ["| reason | trials |", "|---|---|"] + [
        f"| {r} | {n} |" for r, n in sorted(reasons.items(), key=lambda kv: -kv[1])]
    return "\n".join(["## Averages\n", *summary, "\n## Per category", *lines, "\n## Failures by reason\n", *failure_lines])


def merge(runs: list[dict]) -> dict:
    """One results dict from runs of parts of the table: its tables summarised again from all their trials.

    Runs may split the table by scene type (``--scenes cluttered``) or by column (``--only-corrected`` beside
    ``--no-correction``); a trial given twice is an error.
    """
    from executive.evaluation import summarise, trial_result

    trials = [trial for run in runs for trial in run["trials"]]
    results = [trial_result(trial) for trial in trials]
    seen = set()
    for result in results:
        if result.spec.trial in seen:
            sys.exit(f"trial {result.spec.trial} is in more than one results file: give each trial once")
        seen.add(result.spec.trial)
    order = ("single", "cluttered", "stacked")
    table = summarise(sorted(results, key=lambda r: order.index(r.spec.scene)))
    return {"table": table, "trials": trials}


def load(path: str) -> dict:
    with (gzip.open(path, "rt") if path.endswith(".gz") else open(path)) as f:
        return json.load(f)


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__.strip().splitlines()[-1])
    print(render(merge([load(path) for path in sys.argv[1:]])))

"""Render ``executive eval`` results.json files as the Markdown tables of docs/results.md, beside the paper's figures.

A long evaluation may run one scene type per command (``--scenes cluttered``, ...): give every results.json
and the scenes are rendered as one table. Trials are seeded per scene, category and trial number, so the
split runs hold the same trials as one run of all scenes.

Usage: python benchmarks/results_markdown.py eval_out/results.json [more/results.json ...] > table.md
"""
from __future__ import annotations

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
    """One results dict from runs of different scene types, scenes in the paper's order."""
    tables: dict = {}
    for run in runs:
        for scene, modes in run["table"].items():
            if scene in tables:
                sys.exit(f"scene '{scene}' is in more than one results file: give each scene's results once")
            tables[scene] = modes
    order = ("single", "cluttered", "stacked")
    return {"table": {scene: tables[scene] for scene in sorted(tables, key=order.index)},
            "trials": [trial for run in runs for trial in run["trials"]]}


if __name__ == "__main__":
    if len(sys.argv) < 2:
        sys.exit(__doc__.strip().splitlines()[-1])
    print(render(merge([json.loads(open(path).read()) for path in sys.argv[1:]])))

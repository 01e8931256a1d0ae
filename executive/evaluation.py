"""Grasp-success evaluation in simulation: the paper's Tables 5-7 through the same tree ``executive run`` uses.

One trial: build a seeded scene that holds an object of the trial's category,
give the instruction as a user would (click mode: a seeded pixel inside the
visible part of the object, like a person's click, not its centroid; category
mode: the category name), tick the tree until the instruction's result, and
judge from the simulation's ground truth with the paper's criterion: the
object was lifted at least 10 cm, held 2 s without slipping, and placed at the
drop zone. Category trials also record whether the detector's box was on an
object of that category (detection accuracy).

Every trial is a pure function of its ``TrialSpec`` (scene seed, click seed,
torch on one thread), so results do not depend on the number of worker
processes that run them.
"""
from __future__ import annotations

import csv
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np

SCENE_TYPES = ("single", "cluttered", "stacked")
MODES = ("click", "category")
HOLD_S = 2.0  # s lifted without slipping: the paper's criterion, with the simulation's lifted height and slip
PLACE_RADIUS = 0.10  # m from the drop zone centre (x, y)
SETTLE_S = 1.0  # s of physics after the result before the placement is judged
MAX_ROBOT_S = 240.0  # s of robot time a trial may take before it counts as a timeout
CLICK_MARGIN_PX = 3  # a person clicks inside the object, not on its outline


@dataclass(frozen=True)
class TrialSpec:
    index: int
    scene: str
    mode: str
    category: str
    correction: bool
    scene_seed: int
    click_seed: int
    world: str = "plain"  # "randomised": the same scene seed in a randomised world (hardware.sim.randomised)

    @property
    def trial(self) -> "TrialSpec":
        """The same trial at index 0: its place in a run depends on the run's size, its seeds do not."""
        return replace(self, index=0)


@dataclass
class TrialResult:
    spec: TrialSpec
    success: bool
    reason: str  # "" on success; the executive's reason, or the judge's (not_lifted, slipped, not_placed, ...)
    executive_success: bool
    lifted: bool
    held_s: float
    placed: bool
    instruction: dict
    detection_correct: bool | None = None  # category mode only
    attempts: int = 0
    robot_s: float = 0.0
    timings_ms: dict = field(default_factory=dict)
    corrections: list = field(default_factory=list)  # the correction's reason per candidate corrected, all attempts


def trial_specs(scenes, modes, categories, trials: int, seed: int, corrections=(True, False),
                world: str = "plain") -> list[TrialSpec]:
    """All trials of an evaluation, in a fixed order; the same scene seeds for raw and corrected (paired).

    A scene seed depends on the scene type, the category and the trial number only, so an evaluation of a
    subset (``--categories tape``, ``--scenes stacked``) repeats the same trials of the full one.
    """
    from hardware.sim import CATEGORIES, FAMILIES, SHAPE

    kinds = CATEGORIES + FAMILIES + (SHAPE,)  # in the order they came: each kind keeps the seeds it had
    specs = []
    for scene in scenes:
        for mode in modes:
            for category in categories:
                for k in range(trials):
                    scene_seed = (seed * 1_000_003 + SCENE_TYPES.index(scene) * 100_000
                                  + kinds.index(category) * 1_000 + k)
                    for correction in corrections:
                        specs.append(TrialSpec(len(specs), scene, mode, category, correction, scene_seed,
                                               click_seed=scene_seed * 7 + MODES.index(mode), world=world))
    return specs


def click_pixel(visible: np.ndarray, shape: tuple[int, int], seed: int) -> tuple[int, int]:
    """A seeded pixel inside the visible part of an object, away from its outline (a person's click)."""
    import cv2

    mask = np.zeros(shape, np.uint8)
    mask[visible[:, 1], visible[:, 0]] = 1
    inner = cv2.erode(mask, np.ones((2 * CLICK_MARGIN_PX + 1,) * 2, np.uint8))
    rows, cols = np.nonzero(inner if inner.any() else mask)
    i = int(np.random.default_rng(seed).integers(len(rows)))
    return int(cols[i]), int(rows[i])


class _GraspJudge:
    """Watches the candidate objects every tick: how long each stays lifted without slipping in the grip."""

    def __init__(self, sim, objects):
        from hardware.sim.workcell import HELD_HEIGHT, HELD_SLIP  # the same criterion as SimWorkcell.held()

        self.lift_height, self.slip_tolerance = HELD_HEIGHT, HELD_SLIP
        self.sim = sim
        self.objects = list(objects)
        self.best_hold = {o.id: 0.0 for o in self.objects}
        self.lifted = {o.id: False for o in self.objects}
        self._hold_start: dict[int, tuple[float, np.ndarray]] = {}

    def observe(self) -> None:
        now = self.sim.robot.now()
        T_tcp_base = np.linalg.inv(self.sim.tcp_pose())
        for obj in self.objects:
            if self.sim.object_height(obj) < self.lift_height:
                self._hold_start.pop(obj.id, None)
                continue
            self.lifted[obj.id] = True
            in_gripper = (T_tcp_base @ self.sim.object_pose(obj))[:3, 3]
            start = self._hold_start.get(obj.id)
            if start is None or np.linalg.norm(in_gripper - start[1]) > self.slip_tolerance:
                self._hold_start[obj.id] = start = (now, in_gripper)
            self.best_hold[obj.id] = max(self.best_hold[obj.id], now - start[0])


_WORKER: dict = {}


def _init_worker(weights, detector_weights, tree_file, raw_tree_file) -> None:
    import torch

    torch.set_num_threads(1)  # identical arithmetic whatever the number of workers
    from executive.stack import load_detector, load_grasp_net
    from executive.tree_loading import load_tree

    _WORKER["grasp_net"] = load_grasp_net(weights)
    _WORKER["detector"], _WORKER["detector_error"] = load_detector(detector_weights)
    _WORKER["trees"] = {True: tree_file, False: raw_tree_file}  # by TrialSpec.correction
    for path in (tree_file, raw_tree_file):
        load_tree(path)  # fail early on a broken tree


def click_target(sim, category: str):
    """The object a click trial points at: the one the scene was drawn for (in a stacked scene the one on
    top, not another of its category that may lie under it), else the first object of ``category``."""
    if sim.scene.target is not None:
        return sim.objects[sim.scene.target]
    return next(o for o in sim.objects if o.category == category)


def run_trial(spec: TrialSpec) -> TrialResult:
    """Build the trial's scene and stack, give the instruction, tick until its result, judge it."""
    from executive.runner import Runner
    from executive.stack import SimOptions, build_sim_stack
    from executive.tree_loading import load_tree
    from hardware.errors import SceneError
    from hardware.robot_description import load_description
    from hardware.sim.randomised import world_scene

    try:
        scene, _ = world_scene(spec.world, spec.scene, spec.scene_seed, category=spec.category)  # the stack dresses it
    except SceneError as exc:
        # One unbuildable scene must not end an evaluation of thousands of trials; it counts as a failure.
        return _unjudged(spec, "scene_error", {"error": str(exc)})
    stack = build_sim_stack(
        SimOptions(scene=scene, seed=spec.scene_seed, world=spec.world),
        grasp_net=_WORKER["grasp_net"], detector=_WORKER["detector"],
    )
    try:
        sim = stack.sim
        candidates = [o for o in sim.objects if o.category == spec.category]
        if spec.mode == "click":
            target = click_target(sim, spec.category)
            visible = sim.visible_pixels(target)
            if len(visible) == 0:
                return _unjudged(spec, "target_hidden", {})
            u, v = click_pixel(visible, sim.segmentation().shape, spec.click_seed)
            line, watched = f"click {u} {v}", [target]
        else:
            line, watched = f"grasp {spec.category}", candidates
        detection_correct = _detection_correct(stack, sim, candidates) if spec.mode == "category" else None

        results: list[dict] = []
        stack.events.listeners.append(lambda e: results.append(e) if e["event"] == "result" else None)
        judge = _GraspJudge(sim, watched)
        runner = Runner(load_tree(_WORKER["trees"][spec.correction]), stack)
        runner.submit(line)

        def done() -> bool:
            judge.observe()
            return bool(results)

        tick_limit = int(MAX_ROBOT_S / runner.dt)
        if not runner.run_until(done, tick_limit):
            stack.robot.arm.stop()
            return _unjudged(spec, "timeout", {"line": line}, detection_correct)
        result = results[0]
        sim.robot.advance(SETTLE_S)
        drop = np.asarray(load_description().config["workcell"]["drop_zone"][:2])
        held = max(judge.best_hold.values())
        grasped = [o for o in watched if judge.best_hold[o.id] == held][0]
        placed = bool(np.linalg.norm(sim.object_pose(grasped)[:2, 3] - drop) <= PLACE_RADIUS
                      and sim.object_height(grasped) < judge.lift_height)
        lifted = any(judge.lifted.values())
        success = bool(result["success"] and lifted and held >= HOLD_S and placed)
        if success:
            reason = ""
        elif not result["success"]:
            reason = result.get("reason") or "failed"
        else:
            reason = "not_lifted" if not lifted else "slipped" if held < HOLD_S else "not_placed"
        return TrialResult(
            spec, success, reason, bool(result["success"]), lifted, round(float(held), 3), placed,
            result.get("instruction", {"line": line}), detection_correct, int(result.get("attempts", 0)),
            round(float(sim.robot.now()), 3), result.get("timings_ms", {}), result.get("corrections", []),
        )
    finally:
        stack.close()


def trial_result(data: dict) -> TrialResult:
    """A TrialResult from its ``asdict`` form (results.json's trials, trials.jsonl's lines)."""
    return TrialResult(**{**data, "spec": TrialSpec(**data["spec"])})


def append_journal(path: Path, result: TrialResult) -> None:
    """One line per finished trial, so an interrupted evaluation keeps what it measured (see ``read_journal``)."""
    with open(path, "a", encoding="utf-8") as f:
        f.write(json.dumps(asdict(result)) + "\n")


def read_journal(path: Path) -> tuple[dict[TrialSpec, TrialResult], int]:
    """The trials a journal holds, by spec, and how many of its lines were damaged (cut off by an
    interrupted run, or not UTF-8 or not a trial at all): those are skipped, never fatal."""
    done: dict[TrialSpec, TrialResult] = {}
    damaged = 0
    if not path.is_file():
        return done, damaged
    for raw in path.read_bytes().splitlines():
        if not raw.strip():
            continue
        try:
            result = trial_result(json.loads(raw.decode("utf-8")))
        except (ValueError, TypeError, KeyError, AttributeError, RecursionError):  # UnicodeDecodeError is a ValueError
            damaged += 1
            continue
        done[result.spec] = result
    return done, damaged


def rewrite_journal(path: Path, results: list[TrialResult]) -> None:
    """Replace the journal by ``results`` in one step: written beside it, then renamed over it, so a kill at
    any moment leaves either the old journal or the new one, never a partial one."""
    temporary = path.with_name(path.name + ".tmp")
    with open(temporary, "w", encoding="utf-8") as f:
        for result in results:
            f.write(json.dumps(asdict(result)) + "\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(temporary, path)


def _unjudged(spec, reason, instruction, detection_correct=None) -> TrialResult:
    return TrialResult(spec, False, reason, False, False, 0.0, False, instruction, detection_correct)


def _detection_correct(stack, sim, candidates) -> bool:
    """Category mode's target (``perception.category.find_target``) has a box that overlaps (IoU >= 0.5) the
    ground-truth box of such an object. It judges the frame the cycle's first capture then sees (``peek``), so a
    category trial's frames are those of the click trial of the same scene until the two cycles differ."""
    from perception.category import find_target, mask_box
    from perception.errors import PerceptionError

    frame = sim.robot.camera.peek()
    try:
        target = find_target(frame, candidates[0].category, stack.detector, stack.segment, stack.segment_objects, stack.shapes)
    except PerceptionError:
        return False
    box = mask_box(target.mask.mask)
    for obj in candidates:
        pixels = sim.visible_pixels(obj)
        if len(pixels) and _box_iou(box, (*pixels.min(axis=0), *(pixels.max(axis=0) + 1))) >= 0.5:
            return True
    return False


def _box_iou(a, b) -> float:
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def run_trials(specs, workers: int | None, weights=None, detector_weights=None, tree_file=None, raw_tree_file=None,
               progress=None, ray_address: str | None = None) -> list[TrialResult]:
    """Run every trial (in ``workers`` processes, or on Ray); results in spec order, identical either way.

    Corrected trials run ``tree_file`` (default trees/grasp_cycle.xml), raw ones ``raw_tree_file``
    (default trees/grasp_cycle_no_correction.xml, the same cycle without the correction stage).
    With ``ray_address`` (see ``executive.cluster.connected``) the trials run on ``workers`` Ray actors
    (default: one per CPU of the cluster; ``local`` starts a cluster of ``workers`` CPUs) and ``progress``
    sees them in the order they finish.
    """
    from executive.tree_loading import TREE_FILE, packaged_tree

    tree_file = tree_file or TREE_FILE
    raw_tree_file = raw_tree_file or packaged_tree("grasp_cycle_no_correction.xml")
    init_args = (weights, detector_weights, tree_file, raw_tree_file)
    results: list[TrialResult] = []
    if not specs:
        return results

    def finished(result: TrialResult) -> None:
        results.append(result)
        if progress:
            progress(len(results), len(specs), result)

    if ray_address is not None:
        from executive.cluster import connected, run_on_actors

        # A Ray worker's current folder is not the driver's: it gets every path whole.
        absolute = tuple(None if path is None else Path(path).resolve() for path in init_args)
        with connected(ray_address, workers) as ray:
            run_on_actors(ray, specs, workers, absolute, finished)
        return sorted(results, key=lambda r: r.spec.index)
    if (workers or 1) <= 1:
        _init_worker(*init_args)
        for spec in specs:
            finished(run_trial(spec))
        return results
    with ProcessPoolExecutor(workers, mp_context=get_context("spawn"), initializer=_init_worker,
                             initargs=init_args) as pool:
        for result in pool.map(run_trial, specs):
            finished(result)
    return results


# ---- tables -------------------------------------------------------------------------------------

def summarise(results: list[TrialResult]) -> dict:
    """{scene: {mode: {"rows": [per category], "average": {...}, "detection": ...}}}, raw vs corrected."""
    out: dict = {}
    for r in results:
        cell = out.setdefault(r.spec.scene, {}).setdefault(r.spec.mode, {})
        row = cell.setdefault(r.spec.category, {})
        key = "corrected" if r.spec.correction else "raw"
        stats = row.setdefault(key, {"trials": 0, "successes": 0})
        stats["trials"] += 1
        stats["successes"] += int(r.success)
        if r.detection_correct is not None:
            det = row.setdefault("detection", {"trials": 0, "correct": 0})
            det["trials"] += 1
            det["correct"] += int(r.detection_correct)
    table: dict = {}
    for scene, modes in out.items():
        for mode, rows in modes.items():
            entry = {"rows": [], "average": {}}
            for category, row in rows.items():
                line = {"category": category}
                for key in ("corrected", "raw"):
                    if key in row:
                        s = row[key]
                        line[key] = {**s, "percent": round(100.0 * s["successes"] / s["trials"], 1)}
                if "detection" in row:
                    d = row["detection"]
                    line["detection_percent"] = round(100.0 * d["correct"] / d["trials"], 1)
                entry["rows"].append(line)
            for key in ("corrected", "raw"):
                cells = [line[key] for line in entry["rows"] if key in line]
                if cells:
                    trials = sum(c["trials"] for c in cells)
                    successes = sum(c["successes"] for c in cells)
                    entry["average"][key] = {"trials": trials, "successes": successes,
                                             "percent": round(100.0 * successes / trials, 1)}
            dets = [line["detection_percent"] for line in entry["rows"] if "detection_percent" in line]
            if dets:
                entry["average"]["detection_percent"] = round(float(np.mean(dets)), 1)
            table.setdefault(scene, {})[mode] = entry
    return table


def format_tables(table: dict) -> str:
    lines = []
    for scene, modes in table.items():
        for mode, entry in modes.items():
            lines.append(f"\n{scene} scene, {mode} mode")
            header = f"{'category':<11} {'trials':>6} {'corrected %':>12} {'raw %':>8}"
            has_det = "detection_percent" in entry["average"]
            if has_det:
                header += f" {'detection %':>12}"
            lines.append(header)
            for line in entry["rows"] + [{"category": "average", **entry["average"]}]:
                trials = (line.get("corrected") or line.get("raw"))["trials"]
                cells = [f"{line[k]['percent']:.1f}" if k in line else "-" for k in ("corrected", "raw")]
                text = f"{line['category']:<11} {trials:>6} {cells[0]:>12} {cells[1]:>8}"
                if has_det:
                    text += f" {line.get('detection_percent', float('nan')):>12.1f}"
                lines.append(text)
    return "\n".join(lines)


def write_outputs(results: list[TrialResult], table: dict, out: Path, meta: dict) -> list[Path]:
    """results.json (table + every trial), results.csv (one row per trial), one bar chart PNG per scene and mode."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "results.json", out / "results.csv"]
    paths[0].write_text(json.dumps({"meta": meta, "table": table, "trials": [asdict(r) for r in results]}, indent=1))
    with open(paths[1], "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["index", "scene", "mode", "category", "correction", "scene_seed", "success", "reason",
                         "executive_success", "lifted", "held_s", "placed", "detection_correct", "attempts", "robot_s",
                         "corrections"])
        for r in results:
            s = r.spec
            writer.writerow([s.index, s.scene, s.mode, s.category, int(s.correction), s.scene_seed, int(r.success),
                             r.reason, int(r.executive_success), int(r.lifted), r.held_s, int(r.placed),
                             "" if r.detection_correct is None else int(r.detection_correct), r.attempts, r.robot_s,
                             " ".join(r.corrections)])
    for scene, modes in table.items():
        for mode, entry in modes.items():
            path = out / f"success_{scene}_{mode}.png"
            _bar_chart(entry, f"{scene} scene, {mode} mode: grasp success per category", path)
            paths.append(path)
    return paths


def _bar_chart(entry: dict, title: str, path: Path) -> None:
    """Bars per category, corrected (blue) beside raw (red), drawn with OpenCV (no plotting dependency)."""
    import cv2

    rows = entry["rows"] + [{"category": "average", **entry["average"]}]
    width, height, left, bottom, top = 90 * len(rows) + 80, 420, 60, 60, 50
    img = np.full((height, width, 3), 255, np.uint8)
    plot_h = height - bottom - top
    for pct in range(0, 101, 20):
        y = height - bottom - int(plot_h * pct / 100)
        cv2.line(img, (left, y), (width - 10, y), (220, 220, 220), 1)
        cv2.putText(img, str(pct), (15, y + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (0, 0, 0), 1, cv2.LINE_AA)
    for i, row in enumerate(rows):
        x = left + 15 + 90 * i
        for j, (key, colour) in enumerate((("corrected", (200, 80, 30)), ("raw", (40, 40, 210)))):
            if key in row:
                h = int(plot_h * row[key]["percent"] / 100)
                cv2.rectangle(img, (x + 32 * j, height - bottom - h), (x + 32 * j + 28, height - bottom), colour, -1)
        cv2.putText(img, row["category"][:9], (x - 4, height - bottom + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.42,
                    (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, title, (left, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, "corrected", (width - 200, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (200, 80, 30), 1, cv2.LINE_AA)
    cv2.putText(img, "raw", (width - 90, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (40, 40, 210), 1, cv2.LINE_AA)
    cv2.imwrite(str(path), img)


def progress_bar(done: int, total: int, result: TrialResult, stream=sys.stderr) -> None:
    filled = int(30 * done / total)
    ok = "ok" if result.success else result.reason
    stream.write(f"\r[{'#' * filled}{'.' * (30 - filled)}] {done}/{total} last: {result.spec.scene}/"
                 f"{result.spec.mode}/{result.spec.category}: {ok:<20}")
    if done == total:
        stream.write("\n")
    stream.flush()


def failures(results: list[TrialResult]) -> list[str]:
    return [f"trial {r.spec.index} {r.spec.scene}/{r.spec.mode}/{r.spec.category} "
            f"{'corrected' if r.spec.correction else 'raw'} seed {r.spec.scene_seed}: {r.reason}"
            for r in results if not r.success]

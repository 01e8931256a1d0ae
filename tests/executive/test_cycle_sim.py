"""Tick-level tests of the default tree in the simulation: simulated clock, DIRECT mode, seeded scenes.

Faults are injected by wrapping the real components (camera, planner,
gripper); everything else is the product: the sim, Pinocchio, Ruckig,
perception, and py_trees built from trees/grasp_cycle.xml.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from hardware.errors import HardwareReason
from hardware.robot_description import load_description
from hardware.types import GripperStatus, MotionState, RGBDFrame
from motion.errors import PlanningError
from motion.planning import PickPlacePlan
from perception.detector import Detector
from perception.segmentation import BoxPrompt
from perception.types import Grasp2D, GraspMaps, GraspPose, TargetMask

STAGE_ORDER = ["OpenGripper", "ClearView", "Perceive", "SelectTarget", "CorrectPose", "Plan", "Pick", "Lift", "GraspVerify",
               "Carry", "StillHeld", "Place"]


def finished_stages(h, instruction_id):
    return [stage for stage, status in h.stages(instruction_id) if status != "running"]


def test_click_cycle_stage_order_and_blackboard(make_harness):
    h = make_harness()
    h.send(h.click_on())
    result = h.until_result(1)

    assert result["success"], result
    assert h.stages(1, "success") == [(s, "success") for s in STAGE_ORDER]
    # After each stage its outputs are on the blackboard, and nothing of the later stages yet.
    after = h.snapshots
    assert isinstance(after["Perceive"]["/frame"], RGBDFrame)
    assert isinstance(after["Perceive"]["/Attempt/maps"], GraspMaps)
    assert "/mask" not in after["Perceive"]
    assert isinstance(after["SelectTarget"]["/mask"], TargetMask)
    candidates = after["SelectTarget"]["/Attempt/candidates"]
    assert 1 <= len(candidates) <= 5 and all(isinstance(c, Grasp2D) for c in candidates)
    assert after["SelectTarget"]["/Attempt/candidate_index"] == 0
    assert "/Attempt/grasp_pose" not in after["SelectTarget"]
    pose = after["CorrectPose"]["/Attempt/grasp_pose"]
    assert isinstance(pose, GraspPose) and pose.T_base_grasp[2, 2] < -0.9  # top-down approach
    assert after["CorrectPose"]["/Attempt/raw_grasp"] == candidates[0]
    assert "/Attempt/plan" not in after["CorrectPose"]
    plan = after["Plan"]["/Attempt/plan"]
    assert isinstance(plan, PickPlacePlan)
    # The place pose puts the object's centre, not the tool, over the drop zone.
    placed_centre = plan.T_base_place[:2, 3] + (pose.target_center - pose.position)[:2]
    np.testing.assert_allclose(placed_centre, h.stack.planner.config.place[:2], atol=1e-6)
    assert after["Place"]["/reason"] == ""  # emptied when the cycle started, and nothing failed since
    # The result carries both grasps in pixels and the base frame, and per-stage timings.
    assert result["raw_grasp"]["pixels"]["u"] == pytest.approx(candidates[0].center[0])
    assert {"x", "y", "z", "yaw", "opening"} <= set(result["corrected_grasp"]["base"])
    assert set(STAGE_ORDER) <= set(result["timings_ms"])
    # The target left the table and ended in the drop zone, far from where it was.
    target = h.sim.objects[0]
    assert np.linalg.norm(h.sim.object_pose(target)[:2, 3] - pose.position[:2]) > 0.15
    assert h.stack.robot.arm.status().state == MotionState.SUCCEEDED


def test_category_cycle_and_bad_instructions_keep_serving(make_harness):
    prompts = []

    def record_prompts(stack):
        segment = stack.segment
        stack.segment = lambda frame, prompt: prompts.append(prompt) or segment(frame, prompt)

    h = make_harness(wrap=record_prompts)
    category = h.sim.objects[0].category
    bad = ["click 5000 10", "grasp unicorn", "fly away", "click 1 two", '{"op": 3}', "grasp " + "x" * 2000, "cancel"]
    for line in bad:
        h.send(line)
    h.send(f"grasp {category}")
    h.send('{"op": "status"}')
    h.until(lambda: len(h.of("ack")) == len(bad) + 2, max_ticks=5)

    rejected = [(a["reason"], a["line"][:12]) for a in h.of("ack", accepted=False)]
    assert [r for r, _ in rejected] == [
        "outside_image", "unknown_category", "malformed", "malformed", "malformed", "line_too_long", "nothing_to_cancel"
    ]
    (accepted,) = h.of("ack", op="grasp")
    assert accepted["accepted"] and accepted["category"] == category
    (status,) = h.of("ack", op="status")
    assert status["state"]["running"] is None and status["state"]["queued"] == [accepted["id"]]  # not started yet

    result = h.until_result(accepted["id"])
    assert result["success"], result
    assert finished_stages(h, accepted["id"]) == STAGE_ORDER
    assert len(h.of("result")) == 1  # exactly one result, only for the accepted grasp
    # The detector's box goes to the segmenter with its cells' votes, which tell the named object in it.
    assert prompts and all(isinstance(p, BoxPrompt) for p in prompts)
    if isinstance(h.stack.detector, Detector):
        assert all(p.votes is not None and p.votes.shape[1] == 3 for p in prompts)


class FlakyPlanner:
    """The real planner, but the first plan() fails as an unreachable pose (IK failure)."""

    def __init__(self, planner):
        self.planner = planner
        self.calls = 0

    def plan(self, *args, **kwargs):
        self.calls += 1
        if self.calls == 1:
            raise PlanningError("unreachable", "injected: IK found no solution for the grasp pose")
        return self.planner.plan(*args, **kwargs)

    def __getattr__(self, name):
        return getattr(self.planner, name)


def test_ik_failure_moves_to_the_next_candidate(make_harness):
    def wrap(stack):
        stack.planner = FlakyPlanner(stack.planner)

    h = make_harness(scene="cluttered", seed=1, wrap=wrap)  # its banana (object 1) has two grasp candidates
    h.send(h.click_on(1))
    result = h.until_result(1)

    assert result["success"], result
    stages = h.stages(1)
    assert ("Plan", "failure") in stages
    failure = h.of("stage", stage="Plan", status="failure")[0]
    assert failure["reason"] == "unreachable"
    after_failure = finished_stages(h, 1)[finished_stages(h, 1).index("Plan") + 1:]
    assert after_failure[:4] == ["NextCandidate", "CorrectPose", "Plan", "Pick"]
    assert h.snapshots["NextCandidate"]["/Attempt/candidate_index"] == 1
    candidates = h.snapshots["SelectTarget"]["/Attempt/candidates"]
    assert h.snapshots["Plan"]["/Attempt/raw_grasp"] == candidates[1]
    assert result["attempts"] == 1


class SlippingGripper:
    """The real gripper, but it reports "not holding" while ``slips`` > 0; each report-then-open uses one up."""

    def __init__(self, gripper, slips: int):
        self.gripper = gripper
        self.slips = slips
        self.reported = False
        self.max_opening = gripper.max_opening

    def status(self) -> GripperStatus:
        status = self.gripper.status()
        if self.slips > 0 and status.holds_object:
            self.reported = True
            return replace(status, holds_object=False, reason=HardwareReason.CLOSED_EMPTY, detail="injected: slipped")
        return status

    def open(self, width=None):
        if self.reported:
            self.slips -= 1
            self.reported = False
        self.gripper.open(width)

    def close(self, force=None):
        self.gripper.close(force)


def test_slipped_grasp_opens_retreats_and_retries(make_harness):
    def wrap(stack):
        stack.robot.gripper = SlippingGripper(stack.robot.gripper, slips=1)

    h = make_harness(wrap=wrap)
    h.send(h.click_on())
    result = h.until_result(1, max_ticks=6000)

    assert result["success"], result
    assert result["attempts"] == 2
    stages = finished_stages(h, 1)
    verify = stages.index("GraspVerify")
    assert stages[verify:verify + 6] == ["GraspVerify", "Drop", "Retreat", "OpenGripper", "ClearView", "Perceive"]
    assert h.of("stage", stage="GraspVerify", status="failure")[0]["reason"] == "grasp_slipped"
    assert stages[-4:] == ["GraspVerify", "Carry", "StillHeld", "Place"]


def test_a_retry_tries_the_grasp_that_slipped_last(make_harness):
    from perception.selection import repeats

    slipped = []

    def wrap(stack):
        gripper = SlippingGripper(stack.robot.gripper, slips=1)
        status = gripper.status

        def recording_status():
            reply = status()
            if gripper.reported and not slipped:
                import py_trees

                slipped.append(py_trees.blackboard.Blackboard.storage["/Attempt/grasp"])  # what was executed
            return reply

        gripper.status = recording_status
        stack.robot.gripper = gripper

    h = make_harness(wrap=wrap)
    h.send(h.click_on())
    result = h.until_result(1, max_ticks=6000)

    assert result["success"] and result["attempts"] == 2, result
    second = (result["corrected_grasp"] or result["raw_grasp"])["pixels"]
    assert slipped and not repeats(Grasp2D((second["u"], second["v"]), second["angle"], second["width"], 0.0), slipped)


def test_retries_exhausted_reports_failure_with_reason(make_harness):
    def wrap(stack):
        stack.robot.gripper = SlippingGripper(stack.robot.gripper, slips=99)

    h = make_harness(wrap=wrap)
    h.send(h.click_on())
    result = h.until_result(1, max_ticks=12000)

    assert not result["success"]
    assert result["reason"] == "grasp_slipped"
    assert result["attempts"] == 3
    assert finished_stages(h, 1).count("GraspVerify") == 3
    assert "Place" not in finished_stages(h, 1)


class LoosenedInTransit:
    """The real arm, but the gripper opens as the second trajectory of a hold starts (the lift is the first, the
    carry the second): the object falls from the moving hand, as a badly held one may, and only the gripper's
    own state tells the executive so."""

    def __init__(self, arm, gripper):
        self.arm, self.gripper = arm, gripper
        self.held_moves, self.loosened = 0, False

    def execute(self, trajectory):
        self.arm.execute(trajectory)
        self.held_moves = self.held_moves + 1 if self.gripper.status().holds_object else 0
        if self.held_moves == 2 and not self.loosened:
            self.loosened = True
            self.gripper.open()

    def __getattr__(self, name):
        return getattr(self.arm, name)


def test_an_object_that_falls_while_carried_is_not_reported_placed_it_is_grasped_again(make_harness):
    h = make_harness(wrap=lambda stack: setattr(stack.robot, "arm", LoosenedInTransit(stack.robot.arm, stack.robot.gripper)))
    target = h.sim.objects[0]
    h.send(h.click_on())
    result = h.until_result(1, max_ticks=8000)

    stages = finished_stages(h, 1)
    assert h.stack.robot.arm.loosened
    assert h.of("stage", stage="StillHeld", status="failure")[0]["reason"] == "grasp_slipped"
    held = stages.index("StillHeld")
    assert stages[held - 2 : held + 4] == ["GraspVerify", "Carry", "StillHeld", "OpenEmpty", "RetreatEmpty", "OpenGripper"]
    assert stages.count("Place") == 1 and stages[-1] == "Place"
    assert result["success"] and result["attempts"] == 2, result
    drop_zone = np.asarray(load_description().config["workcell"]["drop_zone"][:2])
    assert np.linalg.norm(h.sim.object_pose(target)[:2, 3] - drop_zone) < 0.1


class DroppingGripper(SlippingGripper):
    """Slips once; as it opens, the held object lands on the table ``offset`` (m, base x and y) from the
    object it lay on, as a dropped object may."""

    def __init__(self, gripper, sim, offset):
        super().__init__(gripper, slips=1)
        self.sim, self.offset = sim, offset

    def open(self, width=None):
        if self.reported:
            target = self.sim.objects[self.sim.scene.target]
            put_on_table(self.sim, target, self.sim.object_pose(support_of(self.sim, target))[:2, 3] + self.offset)
        super().open(width)


def support_of(sim, obj):
    """The object nearest below ``obj`` (the one it lies on)."""
    xy = sim.object_pose(obj)[:2, 3]
    return min((o for o in sim.objects if o is not obj), key=lambda o: np.linalg.norm(sim.object_pose(o)[:2, 3] - xy))


def put_on_table(sim, obj, xy):
    """Put ``obj`` upright at ``xy`` on the table, at rest."""
    import pybullet

    _, orientation = pybullet.getBasePositionAndOrientation(obj.body_id, physicsClientId=sim.client)
    upright = pybullet.getQuaternionFromEuler([0.0, 0.0, pybullet.getEulerFromQuaternion(orientation)[2]])
    pybullet.resetBasePositionAndOrientation(obj.body_id, [xy[0], xy[1], 0.3], upright, physicsClientId=sim.client)
    z = pybullet.getBasePositionAndOrientation(obj.body_id, physicsClientId=sim.client)[0][2]
    pybullet.resetBasePositionAndOrientation(obj.body_id, [xy[0], xy[1], z - sim.object_height(obj) + 0.001], upright,
                                             physicsClientId=sim.client)
    pybullet.resetBaseVelocity(obj.body_id, [0, 0, 0], [0, 0, 0], physicsClientId=sim.client)


STACKED_HORSE = 200019  # the horse lies on a box; sideways (base -y) of the box the table is free


def stacked_horse():
    from hardware.sim import build_scene_spec

    scene = build_scene_spec("stacked", STACKED_HORSE, category="horse")
    assert scene.objects[scene.target].category == "horse"
    return scene


@pytest.mark.parametrize("dropped_m", [0.09, 0.18], ids=["beside", "farther"])
def test_a_retry_follows_the_clicked_object_off_the_one_it_lay_on(make_harness, dropped_m):
    h = make_harness(scene=stacked_horse(), seed=STACKED_HORSE,
                     wrap=lambda stack: setattr(stack.robot, "gripper", DroppingGripper(stack.robot.gripper, stack.sim, (0.0, -dropped_m))))
    horse = h.sim.objects[h.sim.scene.target]
    seen = []  # the simulation's ground-truth segmentation when each attempt had chosen its target
    h.stack.events.listeners.append(lambda e: seen.append(h.sim.segmentation())
                                    if e["event"] == "stage" and e["stage"] == "SelectTarget" and e["status"] == "success" else None)
    click = h.click_on(h.sim.scene.target)
    h.send(click)
    result = h.until_result(1, max_ticks=8000)

    # The click's pixel shows the box now; the second attempt took the horse beside it, and placed it.
    assert result["attempts"] == 2 and result["success"], result
    u, v = map(int, click.split()[1:])
    assert seen[1][v, u] != horse.id
    followed = h.snapshots["SelectTarget"]["/mask"].mask
    assert (seen[1][followed] == horse.id).mean() > 0.9
    drop_zone = np.asarray(load_description().config["workcell"]["drop_zone"][:2])
    assert np.linalg.norm(h.sim.object_pose(horse)[:2, 3] - drop_zone) < 0.1


def test_a_retry_does_not_grasp_what_lay_under_an_object_that_is_gone(make_harness):
    h = make_harness(scene=stacked_horse(), seed=STACKED_HORSE,
                     wrap=lambda stack: setattr(stack.robot, "gripper", DroppingGripper(stack.robot.gripper, stack.sim, (0.0, -0.30))))
    box = support_of(h.sim, h.sim.objects[h.sim.scene.target])
    assert box.category == "box"
    box_start = h.sim.object_pose(box)[:3, 3]
    h.send(h.click_on(h.sim.scene.target))
    result = h.until_result(1, max_ticks=8000)

    assert not result["success"] and result["reason"] == "no_object_at_point", result
    assert "not the one clicked before" in result["message"]
    assert finished_stages(h, 1).count("Pick") == 1
    assert np.linalg.norm(h.sim.object_pose(box)[:3, 3] - box_start) < 0.01


class BlindAfterDrop:
    """Wraps the stack's category search (detector and objects) so that it finds nothing once ``gripper`` has
    dropped its object: a dropped toy may lie on its side, in a shape the classifier does not read."""

    def __init__(self, stack, gripper):
        self.gripper = gripper
        find, objects = stack.detector.find, stack.segment_objects
        stack.detector.find = lambda frame, name: self._blind() or find(frame, name)
        stack.segment_objects = lambda frame: [] if self.gripper.dropped else objects(frame)

    def _blind(self):
        if self.gripper.dropped:
            from perception.errors import PerceptionError, PerceptionReason

            raise PerceptionError(PerceptionReason.TARGET_NOT_FOUND, "injected: nothing of the category in view")


class DroppingGripperOnce(DroppingGripper):
    dropped = False

    def open(self, width=None):
        self.dropped = self.dropped or self.reported
        super().open(width)


@pytest.mark.parametrize("dropped_m, followed", [(0.09, True), (0.30, False)], ids=["beside", "gone"])
def test_a_category_retry_follows_the_object_it_found_when_its_shape_is_not_found_again(make_harness, dropped_m, followed):
    def wrap(stack):
        stack.robot.gripper = DroppingGripperOnce(stack.robot.gripper, stack.sim, (0.0, -dropped_m))
        BlindAfterDrop(stack, stack.robot.gripper)

    h = make_harness(scene=stacked_horse(), seed=STACKED_HORSE, wrap=wrap)
    horse = h.sim.objects[h.sim.scene.target]
    h.send("grasp horse")
    result = h.until_result(1, max_ticks=8000)

    assert h.stack.robot.gripper.dropped
    chosen = h.of("stage", stage="SelectTarget", status="success")
    if followed:
        assert result["success"] and result["attempts"] == 2, result
        assert [e["target"]["detection"]["found_by"] for e in chosen][1] == "followed"
        drop_zone = np.asarray(load_description().config["workcell"]["drop_zone"][:2])
        assert np.linalg.norm(h.sim.object_pose(horse)[:2, 3] - drop_zone) < 0.1
    else:
        assert not result["success"] and result["reason"] == "target_not_found", result
        assert len(chosen) == 1 and finished_stages(h, 1).count("Pick") == 1


class LateCamera:
    """The real camera, but it gives no frame until ``silent_s`` robot seconds after the first capture call."""

    def __init__(self, camera, robot, silent_s: float):
        self.camera, self.robot, self.silent_s = camera, robot, silent_s
        self.first_call: float | None = None

    def capture(self):
        if self.first_call is None:
            self.first_call = self.robot.now()
        if self.robot.now() - self.first_call < self.silent_s:
            return None
        return self.camera.capture()


@pytest.mark.parametrize("silent_s, perceive_outcomes", [
    (0.2, ["success"]),  # a frame a few ticks late is waited for (a real camera's takes that long)
    (4.5, ["failure", "failure", "success"]),  # none within frame_timeout_s (2 s) twice: perceived again
])
def test_a_late_camera_frame_is_waited_for_and_a_missing_one_perceived_again(make_harness, silent_s, perceive_outcomes):
    def wrap(stack):
        stack.robot.camera = LateCamera(stack.robot.camera, stack.robot, silent_s)

    h = make_harness(wrap=wrap)
    h.send(h.click_on())
    result = h.until_result(1)

    assert result["success"], result
    perceive = [status for stage, status in h.stages(1) if stage == "Perceive" and status != "running"]
    assert perceive == perceive_outcomes
    assert all(e["reason"] == "no_frame" for e in h.of("stage", stage="Perceive", status="failure"))
    assert result["attempts"] == 1


def test_cancel_during_execute_stops_the_arm_and_the_next_instruction_runs(make_harness):
    h = make_harness(scene="cluttered", seed=1)
    first, second = h.click_on(0), h.click_on(1)
    h.send(first)
    h.send(second)
    arm = h.stack.robot.arm
    h.until(lambda: h.of("stage", stage="Pick", status="running") and arm.status().state == MotionState.MOVING)
    h.runner.run_until(lambda: True, 10)  # well inside the pre-grasp motion
    assert arm.status().state == MotionState.MOVING

    h.send("cancel")
    q_before = arm.joint_positions()
    h.runner.step()  # one tick
    assert arm.status().state == MotionState.STOPPED
    (cancel_ack,) = h.of("ack", op="cancel")
    assert cancel_ack["accepted"] and cancel_ack["cancels"] == 1
    result = h.of("result", id=1)
    assert len(result) == 1 and not result[0]["success"] and result[0]["reason"] == "cancelled"
    assert h.of("stage", stage="Pick", status="invalid")  # the running stage was pre-empted
    # Held: a few more ticks leave the joints where the stop left them.
    h.runner.run_until(lambda: bool(h.of("cycle", id=2)), 3)
    assert np.max(np.abs(arm.joint_positions() - q_before)) < 0.05

    second_result = h.until_result(2, max_ticks=6000)
    assert "Perceive" in finished_stages(h, 2)
    assert second_result["reason"] != "cancelled"
    assert len(h.of("result")) == 2


def test_stop_halts_the_arm_and_withdraws_queued_instructions(make_harness):
    h = make_harness(scene="cluttered", seed=1)
    h.send(h.click_on(0))
    h.send(h.click_on(1))
    arm = h.stack.robot.arm
    h.until(lambda: h.of("stage", stage="Pick", status="running") and arm.status().state == MotionState.MOVING)

    h.send("stop")
    h.runner.handle_inbox()
    assert arm.status().state == MotionState.STOPPED  # stopped before any further tick
    h.runner.step()
    results = {r["id"]: r["reason"] for r in h.of("result")}
    assert results == {1: "stopped", 2: "stopped"}
    assert h.of("result", id=1)[0]["attempts"] == 1  # the stopped attempt is not counted as a retry
    assert h.stack.instructions.idle


def test_queued_instructions_run_in_order_and_a_queued_one_can_be_cancelled(make_harness):
    h = make_harness(scene="cluttered", seed=1)
    h.send(h.click_on(0))
    h.send(h.click_on(1))
    h.send(h.click_on(2))
    h.send("cancel 3")
    h.until(lambda: len(h.of("result")) == 3, max_ticks=12000)
    acks = h.of("ack", accepted=True)
    assert [a["queued"] for a in acks[:3]] == [0, 1, 2]
    assert acks[3]["op"] == "cancel" and acks[3]["cancels"] == 3
    assert [e["id"] for e in h.of("cycle")] == [1, 2]  # 3 never started
    assert [(r["id"], r["reason"]) for r in h.of("result")][0] == (3, "cancelled")
    assert [r["id"] for r in h.of("result")][1:] == [1, 2]


def test_ablation_tree_executes_the_raw_grasp(make_harness):
    h = make_harness(tree="grasp_cycle_no_correction.xml")
    h.send(h.click_on())
    result = h.until_result(1)

    assert result["success"], result
    stages = finished_stages(h, 1)
    assert "RawGrasp" in stages and "CorrectPose" not in stages
    assert result["corrected_grasp"] is None
    candidates = h.snapshots["SelectTarget"]["/Attempt/candidates"]
    assert h.snapshots["RawGrasp"]["/Attempt/grasp"] == candidates[0]

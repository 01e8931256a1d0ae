"""hardware.kinova against the in-process rosbridge server backed by the workcell (driver units on the wire)."""
from __future__ import annotations

import socket
import time

import numpy as np
import pytest

from hardware.errors import HardwareError
from hardware.kinova import connect, write_calibration
from hardware.kinova.actionlib import ABORTED
from hardware.sim import ObjectSpec, SceneSpec
from hardware.types import JointTrajectory, MotionState
from tests.hardware.helpers import BOX_XY, smooth_trajectory, top_down_ik
from tests.hardware.rosbridge_sim_server import RosbridgeSimServer

BOX_SCENE = SceneSpec("one-box", 0, (ObjectSpec("box", (BOX_XY[0], BOX_XY[1], None)),))
SPEED = 3.0  # simulated seconds per wall second: motions take a third of their duration


def wait_for(condition, timeout: float, what: str, poll: float = 0.02):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(poll)
    raise AssertionError(f"{what} within {timeout} s")


def finish(arm, timeout: float = 10.0):
    wait_for(lambda: arm.status().state != MotionState.MOVING, timeout, "the trajectory ended")
    return arm.status()


def settle_gripper(gripper, timeout: float = 6.0):
    time.sleep(0.15)
    wait_for(lambda: not gripper.status().moving, timeout, "the fingers came to rest")
    return gripper.status()


def line(arm, joint: int, delta: float, duration: float) -> JointTrajectory:
    q0 = arm.joint_positions()
    goal = q0.copy()
    goal[joint] += delta
    return smooth_trajectory(arm, goal, duration=duration)


@pytest.fixture(scope="module")
def server():
    with RosbridgeSimServer(BOX_SCENE, speed=SPEED) as server:
        yield server


@pytest.fixture
def calibration(tmp_path, server):
    return write_calibration(tmp_path / "hand_eye.toml", server.cell.camera.T_base_camera)


@pytest.fixture
def robot(server, calibration):
    robot = connect(server.url, calibration, timeout=5.0)
    yield robot
    robot.shutdown()
    server.reject_trajectories, server.ignore_trajectories = None, False
    server.finger_stall_state = ABORTED
    server.arm_ignores_velocities = server.abort_at_end = server.controller_silent = False
    # What would bring a real driver down, whatever the test did: a trajectory cancelled or pre-empted (the
    # empty trajectory, kinova-ros #191), or in/start while a halted trajectory was still being streamed.
    assert server.driver_crashed is None and not server.resumed_streams
    assert not server.cancels


def test_joint_state_is_read_in_radians(server, robot):
    measured = robot.arm.joint_positions()
    truth = server.on_sim(server.cell.arm.joint_positions)
    assert measured == pytest.approx(truth, abs=1e-4)  # the wire carries degrees (float32-free JSON)
    assert robot.arm.joint_names == server.cell.arm.joint_names
    t0 = robot.now()
    robot.advance(0.05)
    assert robot.now() - t0 >= 0.05


def test_trajectory_executes_through_the_action_server(server, robot):
    goals_before = len(server.trajectory_goals)
    robot.arm.execute(line(robot.arm, 0, 0.25, duration=1.5))
    assert robot.arm.status().state == MotionState.MOVING
    status = finish(robot.arm)
    assert status.state == MotionState.SUCCEEDED, status
    assert len(server.trajectory_goals) == goals_before + 1
    wait_for(lambda: np.allclose(robot.arm.joint_positions(), server.on_sim(server.cell.arm.joint_positions), atol=2e-3),
             2.0, "the measurement caught up")
    robot.arm.execute(line(robot.arm, 0, -0.25, duration=1.5))
    assert finish(robot.arm).state == MotionState.SUCCEEDED


def test_success_reported_by_the_clock_without_arriving_is_a_fault(server, robot):
    """kinova-ros succeeds a trajectory by the clock; the adapter checks the measured joints against its end."""
    server.arm_ignores_velocities = True
    robot.arm.execute(line(robot.arm, 0, 0.3, duration=1.0))
    status = finish(robot.arm)
    assert status.state == MotionState.FAULT and status.reason == "not_arrived", status
    assert "joint_1 is 0.30" in status.detail and "short of the trajectory's end" in status.detail


def test_an_abort_at_the_end_of_a_trajectory_that_arrived_is_a_success(server, robot):
    """Older kinova-ros releases abort at the end time when a joint still moves a little."""
    server.abort_at_end = True
    robot.arm.execute(line(robot.arm, 0, 0.2, duration=1.0))
    assert finish(robot.arm).state == MotionState.SUCCEEDED


def test_a_trajectory_the_arm_stopped_short_of_is_not_arrived_and_a_watchdog_abort_a_driver_error(server, robot):
    robot.arm.execute(line(robot.arm, 0, -0.2, duration=3.0))
    wait_for(lambda: robot.arm.status().elapsed > 0.3, 3.0, "the trajectory was accepted")
    server.on_sim(server.cell.arm.stop)  # the arm stops mid-way; the server still succeeds by the clock
    status = finish(robot.arm)
    assert status.state == MotionState.FAULT and status.reason == "not_arrived", status
    robot.arm.execute(line(robot.arm, 0, 0.4, duration=4.0))
    wait_for(lambda: robot.arm.status().elapsed > 0.2, 3.0, "the trajectory was accepted")
    server.on_sim(server.cell.arm.stop)
    server.controller_silent = True  # the controller stops reporting: the server's watchdog aborts after 5 s
    status = finish(robot.arm, timeout=15.0)
    assert status.state == MotionState.FAULT and status.reason == "driver_error", status


@pytest.mark.parametrize("mutate, reason", [
    (lambda q, t: q.__setitem__((slice(None), 1), np.linspace(q[0, 1], 6.0, len(t))), "joint_limits"),
    (lambda q, t: q.__setitem__((slice(None), 0), q[0, 0] + 2.0 * t), "velocity_limits"),  # 2 rad/s on joint 1
    (lambda q, t: q.__setitem__((slice(None), 2), q[:, 2] + 0.3), "start_mismatch"),
    (lambda q, t: q.__setitem__((3, 3), np.nan), "bad_trajectory"),
])
def test_invalid_trajectories_are_refused_before_anything_is_sent(server, robot, mutate, reason):
    goals_before = len(server.trajectory_goals)
    times = np.linspace(0.0, 1.0, 21)
    positions = np.tile(robot.arm.joint_positions(), (len(times), 1))
    mutate(positions, times)
    with pytest.raises(HardwareError) as raised:
        robot.arm.execute(JointTrajectory(robot.arm.joint_names, times, positions))
    assert raised.value.reason == reason
    assert len(server.trajectory_goals) == goals_before


def test_stop_halts_with_in_stop_never_a_cancel_and_the_next_motion_waits_then_restarts_the_driver(server, robot):
    """kinova-ros answers a cancel with an empty trajectory that kills the driver (#191): stop is in/stop, the
    halted goal ends by the server's clock, and only then come in/start and the next goal (the fixture checks
    that no cancel, no pre-emption and no in/start during the halted goal's stream happened)."""
    arm = robot.arm
    arm.execute(line(arm, 0, 0.6, duration=4.0))
    wait_for(lambda: arm.status().elapsed > 0.1, 3.0, "the motion started")
    time.sleep(0.3)
    halted_goal = server.trajectory_goals[-1]
    arm.stop()
    assert arm.status().state == MotionState.STOPPED
    wait_for(lambda: server.api_stopped, 2.0, "in/stop reached the driver")
    time.sleep(0.2)
    held = server.on_sim(server.cell.arm.joint_positions)
    time.sleep(0.4)
    assert server.on_sim(server.cell.arm.joint_positions) == pytest.approx(held, abs=2e-3)  # it stays put
    calls = len(server.service_calls)
    arm.execute(line(arm, 0, -0.2, duration=1.0))
    assert arm.status().state == MotionState.MOVING  # waiting for the halted goal's end, then in/start
    assert finish(arm).state == MotionState.SUCCEEDED
    assert server.service_calls[calls:].count(f"{server.driver}/in/start") == 1 and not server.api_stopped
    assert server.trajectory_goals[-2] == halted_goal  # the next goal went only after it


def test_a_new_trajectory_while_one_runs_halts_it_first(server, robot):
    arm = robot.arm
    arm.execute(line(arm, 0, 0.3, duration=3.0))
    wait_for(lambda: arm.status().elapsed > 0.2, 3.0, "the motion started")
    time.sleep(0.2)
    arm.execute(smooth_trajectory(arm, arm.joint_positions(), duration=1.0))  # from where it is now
    assert finish(arm, timeout=10.0).state == MotionState.SUCCEEDED  # no pre-emption (the fixture checks)
    assert f"{server.driver}/in/stop" in server.service_calls


def test_driver_rejecting_a_goal_is_a_fault_with_its_reason(server, robot):
    server.reject_trajectories = "goal violates the workspace"
    robot.arm.execute(line(robot.arm, 0, 0.1, duration=1.0))
    status = finish(robot.arm)
    assert status.state == MotionState.FAULT
    assert status.reason.startswith("goal_rejected") and "goal violates the workspace" in status.detail


def test_a_goal_the_driver_never_answers_times_out(server, robot):
    server.ignore_trajectories = True
    robot.arm.execute(line(robot.arm, 0, 0.1, duration=1.0))
    status = finish(robot.arm, timeout=8.0)
    assert status.state == MotionState.FAULT and status.reason.startswith("timeout")


@pytest.mark.parametrize("stall", ["aborted", "preempted"])  # kinova-ros now, and older releases
def test_gripper_open_close_and_holds(server, robot, stall):
    from hardware.kinova.actionlib import ABORTED, PREEMPTED

    server.finger_stall_state = {"aborted": ABORTED, "preempted": PREEMPTED}[stall]
    gripper = robot.gripper
    status = settle_gripper(gripper)
    assert status.opening == pytest.approx(gripper.max_opening, abs=2e-3)
    gripper.open(0.06)
    assert gripper.status().moving
    assert settle_gripper(gripper).opening == pytest.approx(0.06, abs=4e-3)
    gripper.close()
    status = settle_gripper(gripper)
    assert not status.holds_object and status.reason == "closed_empty" and status.opening < 0.005
    gripper.open()
    assert settle_gripper(gripper).opening == pytest.approx(gripper.max_opening, abs=2e-3)
    # Down to the box (pybullet IK on the server's own world), close on it: the fingers stall short of closed.
    arm = robot.arm
    home = arm.joint_positions()
    pre = server.on_sim(lambda: top_down_ik(server.cell, (BOX_XY[0], BOX_XY[1], 0.20), home))
    grasp = server.on_sim(lambda: top_down_ik(server.cell, (BOX_XY[0], BOX_XY[1], 0.055), pre))
    for goal in (pre, grasp):
        arm.execute(smooth_trajectory(arm, goal))
        assert finish(arm, timeout=15.0).state == MotionState.SUCCEEDED
        time.sleep(0.15)  # the 20 Hz joint angles catch up with the end of the motion
    gripper.close()
    status = settle_gripper(gripper)
    assert status.holds_object and status.reason is None
    assert 0.03 < status.opening < 0.08  # stopped on the 5.6 cm box
    gripper.open()
    assert not settle_gripper(gripper).holds_object
    arm.execute(smooth_trajectory(arm, pre))
    assert finish(arm, timeout=15.0).state == MotionState.SUCCEEDED


def test_camera_frame_in_si_units_with_the_calibrated_pose(server, robot, calibration):
    colour, depth = robot.camera.topics.colour, robot.camera.topics.depth
    assert not server.subscribed(colour) and not server.subscribed(depth)  # no image traffic while none is wanted
    assert robot.camera.capture() is None  # asks; the pair is on its way
    wait_for(lambda: server.subscribed(colour) and server.subscribed(depth), 2.0, "the image topics were subscribed")
    frame = wait_for(robot.camera.capture, 5.0, "a camera frame")
    # Colour and depth carry their sensors' own stamps (12 ms apart here); the pair came within max_skew_s.
    wait_for(lambda: not server.subscribed(colour) and not server.subscribed(depth), 2.0, "the image topics were left")
    rgb, depth, _ = server.on_sim(server.cell.camera.render)
    assert frame.rgb.dtype == np.uint8 and frame.rgb.shape == rgb.shape
    assert np.mean(frame.rgb == rgb) > 0.99  # the same view (the arm may have moved a pixel's worth)
    valid = depth > 0
    assert np.median(np.abs(frame.depth[valid] - depth[valid])) < 1e-3  # millimetre depth on the wire
    assert frame.K == pytest.approx(server.cell.camera.K)
    assert frame.T_base_camera == pytest.approx(server.cell.camera.T_base_camera)
    assert robot.camera.image_size == (rgb.shape[1], rgb.shape[0])


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def test_unreachable_bridge_is_a_clear_error_within_the_timeout(calibration):
    url = f"ws://127.0.0.1:{_free_port()}"
    started = time.monotonic()
    with pytest.raises(HardwareError) as raised:
        connect(url, calibration, timeout=1.0)
    assert time.monotonic() - started < 4.0  # the timeout, not roslibpy's endless retries
    assert raised.value.reason == "bridge_unreachable"
    assert url in str(raised.value) and "rosbridge_websocket.launch" in str(raised.value)


def test_bad_address_and_silent_driver(server, calibration):
    with pytest.raises(HardwareError) as raised:
        connect("http://127.0.0.1", calibration, timeout=1.0)
    assert raised.value.reason == "bad_url"
    with pytest.raises(HardwareError) as raised:
        connect(server.url, calibration, prefix="j2n6s300", timeout=1.0)  # another robot's topics: nobody publishes
    assert raised.value.reason == "driver_unavailable" and "/j2n6s300_driver/out/joint_angles" in str(raised.value)


def test_connection_dropped_mid_trajectory_faults_and_is_never_resent(server, robot):
    arm = robot.arm
    goals_before = len(server.trajectory_goals)
    arm.execute(line(arm, 0, 0.5, duration=4.0))
    wait_for(lambda: arm.status().elapsed > 0.2, 3.0, "the trajectory was accepted")
    goal_id = server.trajectory_goals[-1]
    server.drop_connections()
    status = wait_for(lambda: arm.status().state != MotionState.MOVING and arm.status(), 5.0, "the loss was noticed")
    assert status.state == MotionState.FAULT and status.reason.startswith("connection_lost")
    if not arm.connected:  # roslibpy comes back after about a second
        with pytest.raises(HardwareError) as raised:
            arm.execute(line(arm, 0, 0.1, duration=1.0))
        assert raised.value.reason == "connection_lost"
        assert robot.gripper.status().reason.startswith("connection_lost")
    stops = server.service_calls.count(f"{server.driver}/in/stop")
    wait_for(lambda: server.client_count > 0 and arm.connected, 10.0, "roslibpy reconnected")
    wait_for(lambda: server.service_calls.count(f"{server.driver}/in/stop") > stops, 3.0,
             "the goal that ran on while disconnected was halted with in/stop on reconnect")
    assert server.trajectory_goals.count(goal_id) == 1  # never resent
    time.sleep(0.3)  # fresh joint angles on the new connection
    arm.execute(line(arm, 0, -0.1, duration=1.0))
    assert finish(arm).state == MotionState.SUCCEEDED
    assert len(server.trajectory_goals) == goals_before + 2 and server.trajectory_goals.count(goal_id) == 1


def test_shutdown_mid_trajectory_halts_the_arm_on_the_driver(server, calibration):
    """The driver's action keeps running when its client goes away: the adapter halts it with in/stop before
    the link closes (a cancel would kill the driver)."""
    robot = connect(server.url, calibration, timeout=5.0)
    arm = robot.arm
    try:
        arm.execute(line(arm, 0, 0.5, duration=4.0))
        wait_for(lambda: arm.status().elapsed > 0.2, 3.0, "the trajectory was accepted")
    finally:
        robot.shutdown()
    assert server.api_stopped, "in/stop was answered before the link closed"
    held = server.on_sim(server.cell.arm.joint_positions)
    time.sleep(0.4)
    assert server.on_sim(server.cell.arm.joint_positions) == pytest.approx(held, abs=2e-3)
    assert server.driver_crashed is None and not server.cancels
    # The driver stays stopped after the executive is gone; the next session's first command starts it.
    wait_for(lambda: server.on_sim(lambda: server._active_trajectory is None), 10.0, "the halted goal ended by the clock")
    robot = connect(server.url, calibration, timeout=5.0)
    try:
        robot.arm.execute(line(robot.arm, 0, -0.1, duration=1.0))
        assert finish(robot.arm).state == MotionState.SUCCEEDED and not server.api_stopped
    finally:
        robot.shutdown()

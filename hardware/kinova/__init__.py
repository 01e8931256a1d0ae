"""The real Kinova Jaco2 (j2s6s200) through the kinova-ros driver, reached over rosbridge with roslibpy.

``connect(url, calibration)`` returns a hardware.interfaces.Robot whose arm,
gripper and camera speak SI units; the driver's degrees and finger units are
converted at this boundary (``units``). Its clock is the wall clock
(``time.monotonic``): ``advance(dt)`` lets dt seconds pass, ``shutdown()``
halts a running trajectory with the driver's in/stop and closes the connection.

Interfaces used on the robot's ROS machine (prefix ``j2s6s200``):

- ``/j2s6s200_driver/out/joint_angles`` (kinova_msgs/JointAngles, degrees),
  ``out/finger_position`` (kinova_msgs/FingerPosition, finger units)
- ``/j2s6s200/follow_joint_trajectory`` (control_msgs/FollowJointTrajectory,
  ROS 1 actionlib; kinova-ros ``joint_trajectory_action_server``)
- ``/j2s6s200_driver/fingers_action/finger_positions`` (kinova_msgs/SetFingersPosition)
- ``/j2s6s200_driver/in/stop`` and ``in/start`` (kinova_msgs/Stop, Start)
- the camera's colour, registered depth and camera-info topics (``camera.CameraTopics``)

See docs/kinova.md for running it on a real arm.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

from hardware.errors import HardwareError, HardwareReason
from hardware.interfaces import Robot
from hardware.kinova.arm import KinovaArm
from hardware.kinova.bridge import Bridge
from hardware.kinova.calibration import load_calibration, write_calibration
from hardware.kinova.camera import CameraTopics, RosCamera
from hardware.kinova.driver import DriverNode
from hardware.kinova.gripper import KinovaGripper

__all__ = ["CameraTopics", "KinovaArm", "KinovaGripper", "RosCamera", "connect", "load_calibration", "write_calibration"]

DEFAULT_PREFIX = "j2s6s200"
DEFAULT_TIMEOUT_S = 5.0
POLL_S = 0.02
STOP_ANSWER_S = 1.0  # at shutdown, how long the last in/stop may take to be answered before the link closes


def _advance(dt: float) -> None:
    if not math.isfinite(dt) or dt < 0:
        raise ValueError(f"advance(dt): dt must be a finite number of seconds >= 0, got {dt}")
    time.sleep(dt)


def connect(url: str, calibration: str | Path, prefix: str = DEFAULT_PREFIX, timeout: float = DEFAULT_TIMEOUT_S,
            camera_topics: CameraTopics = CameraTopics()) -> Robot:
    """Connect to rosbridge at ``url`` (ws://HOST:PORT) and wait (at most ``timeout`` s in all) for the driver.

    Raises HardwareError with one line: ``bad_calibration`` (the file), ``bad_url``,
    ``bridge_unreachable`` (nothing answers at ``url``), ``driver_unavailable``
    (rosbridge answers but the driver, its action servers or the camera are silent).
    """
    T_base_camera = load_calibration(calibration)  # a bad file fails before the network is touched
    deadline = time.monotonic() + timeout
    bridge = Bridge(url, timeout)
    try:
        driver = DriverNode(bridge, prefix)
        arm = KinovaArm(bridge, driver)
        gripper = KinovaGripper(bridge, driver)
        camera = RosCamera(bridge, T_base_camera, camera_topics)
        checks = [
            (lambda: arm.has_measurement, f"no joint angles on {driver.topic('out/joint_angles')} (kinova_robot.launch)"),
            (lambda: gripper.has_measurement, f"no finger positions on {driver.topic('out/finger_position')} (kinova_robot.launch)"),
            (lambda: arm.action_server_seen,
             f"no status from /{prefix}/follow_joint_trajectory (rosrun kinova_driver joint_trajectory_action_server {prefix})"),
            (lambda: gripper.action_server_seen, f"no status from {driver.topic('fingers_action/finger_positions')} (kinova_robot.launch)"),
            (lambda: camera.K is not None, f"no camera info on {camera_topics.info} (start the camera driver)"),
        ]
        while time.monotonic() < deadline and not all(check() for check, _ in checks):
            time.sleep(POLL_S)
        missing = [what for check, what in checks if not check()]
        if missing:
            raise HardwareError(HardwareReason.DRIVER_UNAVAILABLE, f"rosbridge at {url} answers, but after {timeout:g} s: {'; '.join(missing)}")
    except BaseException:
        bridge.close()
        raise

    def shutdown() -> None:
        arm.release()
        driver.wait_for_stop(STOP_ANSWER_S)
        bridge.close()

    return Robot(arm=arm, gripper=gripper, camera=camera, now=time.monotonic, advance=_advance, shutdown=shutdown,
                 name=f"kinova-{prefix}")

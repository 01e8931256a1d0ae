"""hardware.kinova units and calibration file: driver units <-> SI, the opening table round trip, file checks."""
import math

import numpy as np
import pytest

from hardware.errors import HardwareError
from hardware.kinova.calibration import load_calibration, write_calibration
from hardware.kinova.units import (
    closed_finger_units, degrees_from_radians, finger_angle_from_units, finger_units_from_angle,
    finger_units_from_opening, opening_from_finger_units, radians_from_degrees, ros_duration, seconds_from_ros,
)
from hardware.robot_description import load_description


def test_joint_degrees_and_radians():
    assert radians_from_degrees([180.0, -90.0, 360.0]) == pytest.approx([math.pi, -math.pi / 2, 2 * math.pi])
    q = np.array([0.0, 2.9, 1.3, 4.2, 1.4, -0.3])
    assert radians_from_degrees(degrees_from_radians(q)) == pytest.approx(q)


def test_finger_units_are_80_degrees_over_6800():
    assert finger_angle_from_units(6800.0) == pytest.approx(math.radians(80.0))
    assert finger_angle_from_units(3400.0) == pytest.approx(math.radians(40.0))
    assert finger_units_from_angle(math.radians(80.0)) == pytest.approx(6800.0)
    assert finger_units_from_angle([-0.1, 2.0]) == pytest.approx([0.0, 6800.0])  # clipped to the travel


def test_opening_table_round_trip_and_ends():
    gripper = load_description().config["gripper"]
    assert opening_from_finger_units(0.0) == pytest.approx(gripper["max_opening"])
    assert opening_from_finger_units(closed_finger_units()) == pytest.approx(0.0, abs=1e-9)
    assert finger_angle_from_units(closed_finger_units()) == pytest.approx(gripper["closed_angle"])
    openings = np.linspace(0.002, gripper["max_opening"], 40)
    units = finger_units_from_opening(openings)
    assert np.all(np.diff(units) < 0)  # wider opening, fewer units
    assert opening_from_finger_units(units) == pytest.approx(openings, abs=1e-9)
    # The same table the simulation uses: an angle from the config lands on its opening.
    for angle, opening in zip(gripper["finger_angle"], gripper["opening"]):
        assert opening_from_finger_units(finger_units_from_angle(angle)) == pytest.approx(opening, abs=1e-9)


def test_ros_time_round_trip():
    for seconds in (0.0, 0.02, 1.5, 12.999999999, 1765700000.25):
        stamp = ros_duration(seconds)
        assert 0 <= stamp["nsecs"] < 1_000_000_000
        assert seconds_from_ros(stamp) == pytest.approx(seconds, abs=1e-6)
    assert seconds_from_ros({"sec": 3, "nanosec": 500_000_000}) == pytest.approx(3.5)  # ROS 2 field names


def _pose():
    c, s = math.cos(0.3), math.sin(0.3)
    T = np.eye(4)
    T[:3, :3] = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0.05, -0.45, 0.75]
    return T


def test_calibration_round_trip_and_quaternion_form(tmp_path):
    T = _pose()
    assert load_calibration(write_calibration(tmp_path / "cal.toml", T, comment="bench test")) == pytest.approx(T)
    quaternion_file = tmp_path / "quat.toml"
    quaternion_file.write_text("[T_base_camera]\ntranslation = [0.0, -0.45, 0.75]\nquaternion_xyzw = [1.0, 0.0, 0.0, 0.0]\n")
    expected = np.diag([1.0, -1.0, -1.0, 1.0])
    expected[:3, 3] = [0.0, -0.45, 0.75]
    assert load_calibration(quaternion_file) == pytest.approx(expected)


@pytest.mark.parametrize("text, complaint", [
    ("x = 1\n", "no [T_base_camera]"),
    ("[T_base_camera]\nmatrix = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n", "shape"),
    ("[T_base_camera]\nmatrix = [[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]\n", "not a rotation"),
    ("[T_base_camera]\nmatrix = [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,1,1]]\n", "last row"),
    ("[T_base_camera]\ntranslation = [0, 0, 1]\nquaternion_xyzw = [0, 0, 0, 2]\n", "norm"),
    ("[T_base_camera]\ntranslation = [0, 0, 1]\n", "needs matrix"),
    ("[T_base_camera]\nmatrx = 1\n", "unknown key"),
    ("[T_base_camera\n", "not valid TOML"),
])
def test_bad_calibration_files_name_the_file_and_the_problem(tmp_path, text, complaint):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(HardwareError) as raised:
        load_calibration(path)
    assert raised.value.reason == "bad_calibration"
    assert str(path) in str(raised.value) and complaint in str(raised.value)
    assert "\n" not in str(raised.value)


def test_missing_calibration_file(tmp_path):
    with pytest.raises(HardwareError, match="no such calibration file") as raised:
        load_calibration(tmp_path / "absent.toml")
    assert raised.value.reason == "bad_calibration"

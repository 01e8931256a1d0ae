"""Perceive: capture an RGB-D frame and run the grasp network on it in the worker thread."""
from __future__ import annotations

from py_trees.common import Status
from py_trees.ports import PortInformation

from executive.behaviours.base import StageBehaviour
from executive.behaviours.ports import NumberPort
from executive.errors import CycleReason
from hardware.types import RGBDFrame
from perception.types import GraspMaps


class Perceive(StageBehaviour):
    """Outputs the frame and the network's grasp maps; fails with ``no_frame`` when the camera gives none
    within ``frame_timeout_s`` (a real camera's frame takes a few ticks to arrive; the simulated one is there
    at once)."""

    STAGE = "perceive"
    INPUT_PORTS = {"frame_timeout_s": NumberPort(float, description="robot seconds to wait for a camera frame",
                                                 default_value=2.0, low=0.0, high=60.0)}
    OUTPUT_PORTS = {
        "frame": PortInformation(RGBDFrame, description="the RGB-D frame perceived"),
        "maps": PortInformation(GraspMaps, description="grasp quality / angle / width per pixel"),
    }

    def initialise(self) -> None:
        self._asked_at = self.stack.robot.now()
        self._capture()

    def _capture(self) -> None:
        self._frame = self.stack.robot.camera.capture()
        if self._frame is not None:
            self.start_work(self.stack.grasp_net.predict, self._frame)

    def update(self) -> Status:
        if self._frame is None:
            self._capture()
        if self._frame is None:
            timeout = self.get_input("frame_timeout_s")
            if self.stack.robot.now() - self._asked_at < timeout:
                return Status.RUNNING
            return self.fail(CycleReason.NO_FRAME, f"the camera gave no frame within {timeout:g} s")
        status, maps = self.poll_work()
        if status != Status.SUCCESS:
            return status
        self._set_output("frame", self._frame)
        self._set_output("maps", maps)
        return Status.SUCCESS

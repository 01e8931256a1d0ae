"""Perceive: capture an RGB-D frame and run the grasp network on it in the worker thread."""
from __future__ import annotations

from py_trees.common import Status
from py_trees.ports import PortInformation

from executive.behaviours.base import StageBehaviour
from executive.errors import CycleReason
from hardware.types import RGBDFrame
from perception.types import GraspMaps


class Perceive(StageBehaviour):
    """Outputs the frame and the network's grasp maps; fails with ``no_frame`` when the camera has none."""

    STAGE = "perceive"
    INPUT_PORTS: dict = {}
    OUTPUT_PORTS = {
        "frame": PortInformation(RGBDFrame, description="the RGB-D frame perceived"),
        "maps": PortInformation(GraspMaps, description="grasp quality / angle / width per pixel"),
    }

    def initialise(self) -> None:
        self._frame = self.stack.robot.camera.capture()
        if self._frame is not None:
            self.start_work(self.stack.grasp_net.predict, self._frame)

    def update(self) -> Status:
        if self._frame is None:
            return self.fail(CycleReason.NO_FRAME, "the camera gave no frame")
        status, maps = self.poll_work()
        if status != Status.SUCCESS:
            return status
        self._set_output("frame", self._frame)
        self._set_output("maps", maps)
        return Status.SUCCESS

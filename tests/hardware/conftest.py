"""Fixtures for the simulation tests: a seeded workcell with one box at the workspace centre."""
import pytest

from hardware.sim import ObjectSpec, SceneSpec, SimWorkcell
from tests.hardware.helpers import BOX_XY


@pytest.fixture
def box_cell():
    spec = SceneSpec("one-box", 0, (ObjectSpec("box", (BOX_XY[0], BOX_XY[1], None)),))
    with SimWorkcell(spec, depth_noise=False) as cell:
        yield cell

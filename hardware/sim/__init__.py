"""The pybullet workcell: a Kinova Jaco2 j2s6s200 with movable fingers at a table, a top-down RGB-D camera
and procedurally built objects of the paper's ten categories (see ``objects``), in scenes from a name and a
seed or from a JSON scene file (see ``scenes``).
"""
import ctypes
import os
import sys


def _import_pybullet_quietly() -> None:
    """pybullet's C module prints a build-time banner on stderr at import; keep CLI output to what we say."""
    if "pybullet" in sys.modules:
        return
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no real stderr file descriptor (embedded / captured): import as is
        import pybullet  # noqa: F401
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
        import pybullet  # noqa: F401
        ctypes.CDLL(None).fflush(None)  # flush C's buffers while they still lead to /dev/null
    finally:
        os.dup2(saved, 2)
        os.close(saved)
        os.close(devnull)


_import_pybullet_quietly()

from hardware.sim.objects import CATEGORIES, FAMILIES, OBJECT_SETS, SHAPE  # noqa: E402
from hardware.sim.scenes import DEFAULT_SCENE_FILE, SCENE_NAMES, ObjectSpec, SceneSpec, build_scene_spec, load_scene_file  # noqa: E402
from hardware.sim.workcell import SceneObject, SimWorkcell  # noqa: E402

__all__ = ["CATEGORIES", "FAMILIES", "OBJECT_SETS", "SHAPE", "DEFAULT_SCENE_FILE", "SCENE_NAMES", "ObjectSpec", "SceneSpec", "SceneObject", "SimWorkcell",
           "build_scene_spec", "load_scene_file"]

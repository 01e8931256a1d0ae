"""The pybullet workcell: a Kinova Jaco2 j2s6s200 with movable fingers at a table, a top-down RGB-D camera
and procedurally built objects of the paper's ten categories (see ``objects``), in scenes from a name and a
seed or from a JSON scene file (see ``scenes``).
"""
from hardware.sim.objects import CATEGORIES, SHAPE
from hardware.sim.scenes import SCENE_NAMES, ObjectSpec, SceneSpec, build_scene_spec, load_scene_file
from hardware.sim.workcell import SceneObject, SimWorkcell

__all__ = ["CATEGORIES", "SHAPE", "SCENE_NAMES", "ObjectSpec", "SceneSpec", "SceneObject", "SimWorkcell",
           "build_scene_spec", "load_scene_file"]

"""Scenes: seeded and reproducible, resting on the table; scene files round-trip and bad ones fail with one line."""
import json

import numpy as np
import pytest

from hardware.errors import SceneError
from hardware.sim import CATEGORIES, SimWorkcell, build_scene_spec, load_scene_file
from hardware.sim.scenes import write_scene_file


def _fresh_spec(name, seed):
    build_scene_spec.cache_clear()  # rebuild from scratch: the cache would hand back the same object
    return build_scene_spec(name, seed)


@pytest.mark.parametrize("name", ["single", "cluttered", "stacked"])
def test_same_seed_gives_the_same_scene(name):
    a, b = _fresh_spec(name, 11), _fresh_spec(name, 11)
    assert [o.category for o in a.objects] == [o.category for o in b.objects]
    for oa, ob in zip(a.objects, b.objects):
        assert np.allclose(oa.position, ob.position, atol=1e-9, rtol=0)
        assert np.allclose(oa.orientation, ob.orientation, atol=1e-9, rtol=0)
    assert [o.position for o in _fresh_spec(name, 12).objects] != [o.position for o in a.objects]


def test_scene_types_have_their_shape():
    for seed in range(3):
        assert len(build_scene_spec("single", seed).objects) == 1
        assert 4 <= len(build_scene_spec("cluttered", seed).objects) <= 8
        stacked = build_scene_spec("stacked", seed)
        lowest = []
        with SimWorkcell(stacked, depth_noise=False, camera_size=(64, 48)) as cell:
            lowest = [cell.object_height(o) for o in cell.objects]
        assert max(lowest) > 0.01  # something lies on top of another object


def test_workcells_with_the_same_seed_are_identical():
    cells = [SimWorkcell("cluttered", seed=4, camera_size=(160, 120)) for _ in range(2)]
    try:
        poses = [[c.object_pose(o) for o in c.objects] for c in cells]
        for pa, pb in zip(*poses):
            assert np.allclose(pa, pb, atol=1e-9, rtol=0)
        frames = [c.robot.camera.capture() for c in cells]
        assert np.array_equal(frames[0].rgb, frames[1].rgb)
        assert np.array_equal(frames[0].depth, frames[1].depth)  # noise on, same seed
        clean = [c.camera.render()[1] for c in cells]
        assert np.array_equal(clean[0], clean[1])
        assert np.array_equal(cells[0].segmentation(), cells[1].segmentation())
        for c in cells:  # every object rests on the table or on another object, in view
            for obj in c.objects:
                assert -0.005 < c.object_height(obj) < 0.15
                assert len(c.visible_pixels(obj)) > 0
    finally:
        for c in cells:
            c.close()


def test_every_category_builds_and_rests(tmp_path):
    objects = [{"category": cat, "position": [-0.2 + 0.1 * (i % 5), -0.35 - 0.15 * (i // 5)], "yaw": 0.1 * i}
               for i, cat in enumerate(CATEGORIES)]
    objects.append({"urdf": "pybullet_data:random_urdfs/005/005.urdf", "position": [0.25, -0.2], "scale": 0.5})
    path = tmp_path / "all.json"
    path.write_text(json.dumps({"objects": objects}))
    with SimWorkcell(path, depth_noise=False, camera_size=(64, 48)) as cell:
        cell.robot.advance(0.5)
        for obj in cell.objects:
            assert abs(cell.object_height(obj)) < 0.003, obj.name
        assert [o.category for o in cell.objects] == list(CATEGORIES) + ["shape"]


@pytest.mark.parametrize("shape_variants", [False, True])
def test_scene_file_round_trip(tmp_path, shape_variants):
    """A randomised world's scene keeps its shape seeds in its file; a plain scene's file has none."""
    spec = build_scene_spec("cluttered", 2, shape_variants=shape_variants)
    path = tmp_path / "scene.json"
    write_scene_file(spec, path)
    written = json.loads(path.read_text())["objects"]
    assert [o.get("shape") for o in written] == [o.shape for o in spec.objects]
    assert all(o.shape is not None for o in spec.objects if o.urdf is None) == shape_variants
    again = load_scene_file(path)
    assert again.objects == spec.objects
    with SimWorkcell(spec, depth_noise=False, camera_size=(64, 48)) as a, \
            SimWorkcell(path, depth_noise=False, camera_size=(64, 48)) as b:
        for oa, ob in zip(a.objects, b.objects):
            assert np.allclose(a.object_pose(oa), b.object_pose(ob), atol=1e-9)


@pytest.mark.parametrize("content, expected", [
    ({"objects": [{"category": "giraffe", "position": [0, -0.45]}]}, "unknown category 'giraffe'"),
    ({"objects": [{"mesh": "missing.obj", "position": [0, -0.45]}]}, "mesh file 'missing.obj' not found"),
    ({"objects": [{"urdf": "missing.urdf", "position": [0, -0.45]}]}, "urdf file 'missing.urdf' not found"),
    ({"objects": [{"urdf": "bad_mesh.urdf", "position": [0, -0.45]}]}, "refers to mesh 'nothere.obj'"),
    ({"objects": [{"category": "box"}]}, "missing 'position'"),
    ({"objects": [{"category": "box", "position": [0, "x"]}]}, "'position' must be"),
    ({"objects": [{"category": "box", "position": [3.0, -0.45]}]}, "off the table"),
    ({"objects": [{"category": "box", "position": [0, -0.45], "colour": "red"}]}, "unknown key(s) colour"),
    ({"objects": [{"category": "box", "position": [0, -0.45], "shape": -1}]}, "'shape' must be an integer 0..4294967295"),
    ({"objects": [{"category": "box", "position": [0, -0.45], "shape": True}]}, "'shape' must be an integer"),
    ({"objects": [{"category": "box", "position": [0, -0.45], "shape": 2.5}]}, "'shape' must be an integer"),
    ({"objects": [{"urdf": "pybullet_data:random_urdfs/005/005.urdf", "position": [0, -0.45], "shape": 3}]},
     "'shape' (a shape variant seed) is for the procedural categories"),
    ({"objects": []}, "non-empty 'objects' list"),
])
def test_bad_scene_files_fail_with_one_line(tmp_path, content, expected):
    (tmp_path / "bad_mesh.urdf").write_text(
        '<robot name="b"><link name="l"><collision><geometry><mesh filename="nothere.obj"/></geometry></collision></link></robot>')
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(content))
    with pytest.raises(SceneError) as err:
        load_scene_file(path)
    message = str(err.value)
    assert expected in message and str(path) in message and "\n" not in message


def test_unreadable_files_and_unknown_names_fail_with_one_line(tmp_path):
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(SceneError, match="not valid JSON"):
        load_scene_file(broken)
    with pytest.raises(SceneError, match="cannot read scene file"):
        load_scene_file(tmp_path / "absent.json")
    with pytest.raises(SceneError, match="unknown scene 'kitchen'"):
        SimWorkcell("kitchen")


def test_scene_with_a_required_category_holds_it_in_every_scene_type():
    for name in ("single", "cluttered", "stacked"):
        spec = build_scene_spec(name, 11, category="lemon")
        assert "lemon" in [o.category for o in spec.objects]
    assert build_scene_spec("cluttered", 11, category="lemon") == build_scene_spec("cluttered", 11, category="lemon")
    with pytest.raises(SceneError, match="known categories"):
        build_scene_spec("single", 0, category="spaceship")


def test_a_scene_drawn_for_a_category_names_its_target_and_a_stacked_target_lies_on_another_object():
    for seed in range(3):
        stacked = build_scene_spec("stacked", 209000 + seed, category="box")  # boxes are also stack bases
        assert stacked.objects[stacked.target].category == "box"
        with SimWorkcell(stacked, depth_noise=False, camera_size=(64, 48)) as cell:
            assert cell.object_height(cell.objects[stacked.target]) > 0.01
    assert build_scene_spec("cluttered", 3).target is None


def test_a_stacked_dinosaur_scene_that_needs_more_than_thirty_draws_builds():
    """Seed 203018 (trial 18 of the evaluation's stacked dinosaurs) found no stable draw in 30 attempts,
    which ended a 50-trial evaluation; its 32nd draw rests with the dinosaur on another object."""
    spec = build_scene_spec("stacked", 203018, category="dinosaur")
    assert spec.objects[spec.target].category == "dinosaur"

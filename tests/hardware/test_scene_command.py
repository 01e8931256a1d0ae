"""``executive scene`` writes the camera view and ground truth; same seed, same files; bad input -> one line, exit 2."""
import json

import cv2
import numpy as np

from executive.cli import main

FILES = ("rgb.png", "depth.png", "camera.json", "objects.json", "scene.json")


def test_scene_command_writes_all_files_reproducibly(tmp_path, capsys):
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        assert main(["scene", "--scene", "cluttered", "--seed", "3", "--out", str(out), "--width", "320", "--height", "240"]) == 0
    for name in FILES:
        assert (outs[0] / name).read_bytes() == (outs[1] / name).read_bytes(), name
    rgb = cv2.imread(str(outs[0] / "rgb.png"))
    depth = cv2.imread(str(outs[0] / "depth.png"), cv2.IMREAD_UNCHANGED)
    assert rgb.shape == (240, 320, 3) and depth.dtype == np.uint16 and depth.shape == (240, 320)
    camera = json.loads((outs[0] / "camera.json").read_text())
    assert camera["width"] == 320 and np.array(camera["K"]).shape == (3, 3) and np.array(camera["T_base_camera"]).shape == (4, 4)
    assert abs(np.median(depth) * camera["depth_scale"] - camera["T_base_camera"][2][3]) < 0.01  # mostly table
    objects = json.loads((outs[0] / "objects.json").read_text())["objects"]
    assert objects
    for obj in objects:
        u0, v0, u1, v1 = obj["bbox"]
        u, v = obj["click"]
        assert u0 <= u <= u1 and v0 <= v <= v1
        assert abs(depth[v, u] * 0.001 - camera["T_base_camera"][2][3]) > 0.01 or depth[v, u] == 0  # on the object, not the table
    # the written scene file rebuilds the same scene
    assert main(["scene", "--scene", str(outs[0] / "scene.json"), "--seed", "3", "--out", str(tmp_path / "c"),
                 "--width", "320", "--height", "240"]) == 0
    again = json.loads((tmp_path / "c" / "objects.json").read_text())["objects"]
    assert [o["bbox"] for o in again] == [o["bbox"] for o in objects]


def test_scene_command_bad_input_exits_2_with_one_line(tmp_path, capsys):
    assert main(["scene", "--scene", "kitchen", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown scene 'kitchen'" in err and "\n" not in err
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"objects": [{"category": "unicorn", "position": [0, -0.45]}]}))
    assert main(["scene", "--scene", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown category 'unicorn'" in err and "\n" not in err

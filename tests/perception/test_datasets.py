"""Cornell and Jacquard readers on tiny fixture datasets written by the tests, and the splits."""
from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from perception.training.datasets import (CornellDataset, JacquardDataset, open_dataset, read_cornell_rectangles,
                                 read_jacquard_grasps, split_indices)
from perception.errors import PerceptionError


def write_cornell_image(folder, number: int, rectangles: str, depth: str = "tiff"):
    folder.mkdir(parents=True, exist_ok=True)
    name = f"pcd{number:04d}"
    rgb = np.zeros((480, 640, 3), np.uint8)
    rgb[..., 0] = 200  # red in RGB order
    cv2.imwrite(str(folder / f"{name}r.png"), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    (folder / f"{name}cpos.txt").write_text(rectangles)
    if depth == "tiff":
        cv2.imwrite(str(folder / f"{name}d.tiff"), np.full((480, 640), 0.6, np.float32))
    elif depth == "cloud":
        header = ("# .PCD v.7 - Point Cloud Data file format\nFIELDS x y z rgb index\nSIZE 4 4 4 4 4\n"
                  "TYPE F F F F U\nCOUNT 1 1 1 1 1\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n")
        (folder / f"{name}.txt").write_text(header + "0.3 0.4 0.0 1.2e+07 0\n0 0 0.5 1.2e+07 641\n")
    return name


RECT = "253 319.7\n309 324\n307 350\n251 345.7\n"


def test_cornell_reader_reads_images_rectangles_and_tiff_depth(tmp_path):
    write_cornell_image(tmp_path / "01", 100, RECT + "NaN 3\n1 2\n3 4\n5 6\n" + RECT)
    ds = CornellDataset(tmp_path)
    assert len(ds) == 1 and ds.name(0) == "pcd0100"
    sample = ds[0]
    assert sample.rgb.shape == (480, 640, 3) and tuple(sample.rgb[0, 0]) == (200, 0, 0)
    assert sample.depth.dtype == np.float32 and sample.depth[10, 10] == pytest.approx(0.6)
    assert len(sample.rectangles) == 2  # the NaN rectangle is skipped
    r = sample.rectangles[0]
    assert r.length == pytest.approx(math.hypot(56, 4.3)) and r.jaw == pytest.approx(math.hypot(2, 26))
    assert r.angle == pytest.approx(math.atan2(4.3, 56))
    assert sample.mask is None


def test_cornell_depth_from_the_point_cloud(tmp_path):
    write_cornell_image(tmp_path, 3, RECT, depth="cloud")
    depth = CornellDataset(tmp_path)[0].depth
    assert depth[0, 0] == pytest.approx(0.5)  # sqrt(0.3^2 + 0.4^2)
    assert depth[1, 1] == pytest.approx(0.5)  # index 641 = row 1, column 1
    assert np.count_nonzero(depth) == 2  # every other pixel is a hole


@pytest.mark.parametrize("content,line", [
    (RECT + "12 13 14\n", 5),
    ("253 319.7\n309 abc\n", 2),
    (RECT + "1 2\n3 4\n", 6),
])
def test_malformed_cornell_lines_name_the_file_and_line(tmp_path, content, line):
    path = tmp_path / "pcd0001cpos.txt"
    path.write_text(content)
    with pytest.raises(PerceptionError) as info:
        read_cornell_rectangles(path)
    assert info.value.reason == "bad_dataset" and f"{path}:{line}:" in str(info.value)


def test_missing_depth_and_empty_folders_are_clear_errors(tmp_path):
    write_cornell_image(tmp_path / "a", 7, RECT, depth="none")
    with pytest.raises(PerceptionError, match="no depth"):
        CornellDataset(tmp_path / "a")[0]
    (tmp_path / "empty").mkdir()
    with pytest.raises(PerceptionError) as info:
        CornellDataset(tmp_path / "empty")
    assert "no Cornell files" in str(info.value) and str(tmp_path / "empty") in str(info.value)
    with pytest.raises(PerceptionError, match="no Jacquard files"):
        open_dataset(f"jacquard:{tmp_path / 'empty'}")
    with pytest.raises(PerceptionError, match="not a folder"):
        open_dataset(f"cornell:{tmp_path / 'nowhere'}")
    with pytest.raises(PerceptionError, match="cornell:PATH or jacquard:PATH"):
        open_dataset(f"coco:{tmp_path}")


def write_jacquard_image(root, scene: int, obj: str, grasps: str, size: int = 64):
    folder = root / obj
    folder.mkdir(parents=True, exist_ok=True)
    prefix = folder / f"{scene}_{obj}_"
    rgb = np.full((size, size, 3), 90, np.uint8)
    cv2.imwrite(f"{prefix}RGB.png", rgb)
    cv2.imwrite(f"{prefix}perfect_depth.tiff", np.full((size, size), 1.5, np.float32))
    mask = np.zeros((size, size), np.uint8)
    mask[20:40, 10:50] = 255
    cv2.imwrite(f"{prefix}mask.png", mask)
    (folder / f"{scene}_{obj}_grasps.txt").write_text(grasps)


def test_jacquard_reader_reads_grasps_depth_and_mask(tmp_path):
    write_jacquard_image(tmp_path, 0, "1a2b3c", "30.0;30.0;90.0;20.0;8.0\n10;12;-30.5;40;10\n")
    ds = open_dataset(f"jacquard:{tmp_path}")
    assert isinstance(ds, JacquardDataset) and ds.name(0) == "0_1a2b3c" and ds.object_id(0) == "1a2b3c"
    sample = ds[0]
    assert sample.depth[0, 0] == pytest.approx(1.5) and sample.mask.sum() == 20 * 40
    first, second = sample.rectangles
    assert first.center == pytest.approx((30.0, 30.0))
    assert abs(first.angle) == pytest.approx(math.pi / 2)  # theta counts from +u towards +v
    assert (first.length, first.jaw) == (pytest.approx(20.0), pytest.approx(8.0))
    assert second.angle == pytest.approx(math.radians(-30.5))


@pytest.mark.parametrize("content,line", [("1;2;3;4\n", 1), ("1;2;3;4;5\n\n1;2;x;4;5\n", 3), ("1;2;3;-4;5\n", 1)])
def test_malformed_jacquard_lines_name_the_file_and_line(tmp_path, content, line):
    path = tmp_path / "0_obj_grasps.txt"
    path.write_text(content)
    with pytest.raises(PerceptionError) as info:
        read_jacquard_grasps(path)
    assert f"{path}:{line}:" in str(info.value)


def test_jacquard_sample_without_its_mask_names_the_missing_file(tmp_path):
    write_jacquard_image(tmp_path, 1, "obj", "1;2;3;4;5\n")
    (tmp_path / "obj" / "1_obj_mask.png").unlink()
    with pytest.raises(PerceptionError, match="1_obj_mask.png is missing"):
        JacquardDataset(tmp_path)[0]


def test_image_and_object_wise_splits(tmp_path):
    for obj in range(10):
        for scene in range(3):
            write_jacquard_image(tmp_path, scene, f"obj{obj}", "1;2;3;4;5\n", size=8)
    ds = JacquardDataset(tmp_path)
    train, test = split_indices(ds, "image")
    assert len(test) == 3 and len(train) == 27 and not set(train) & set(test)
    assert split_indices(ds, "image") == (train, test)  # seeded
    train, test = split_indices(ds, "object")
    test_objects = {ds.object_id(i) for i in test}
    assert len(test_objects) == 1 and len(test) == 3
    assert not test_objects & {ds.object_id(i) for i in train}
    with pytest.raises(PerceptionError, match="use one of image, object"):
        split_indices(ds, "scene")


def test_cornell_object_split_needs_the_object_mapping(tmp_path):
    for n in range(4):
        write_cornell_image(tmp_path, n, RECT)
    ds = CornellDataset(tmp_path)
    with pytest.raises(PerceptionError, match="object_ids.txt"):
        split_indices(ds, "object")
    (tmp_path / "object_ids.txt").write_text("pcd0000 mug\npcd0001 mug\npcd0002 pen\npcd0003 pen\n")
    train, test = split_indices(CornellDataset(tmp_path), "object", test_fraction=0.5)
    assert len(test) == 2 and len({CornellDataset(tmp_path).object_id(i) for i in test}) == 1

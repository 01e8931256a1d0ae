"""Write what the workcell's camera sees, with ground truth, to a folder (used by ``executive scene``).

Files: ``rgb.png``; ``depth.png`` (uint16, millimetres, 0 = no reading);
``camera.json`` (K, T_base_camera in the OpenCV optical convention, width,
height, depth_scale, stamp); ``objects.json`` (per visible object: id, name,
category, 4x4 pose in the base frame, pixel bounding box [u0, v0, u1, v1]
inclusive, a click pixel [u, v] well inside the visible region, visible pixel
count); ``scene.json`` (the scene file: reload it with ``--scene scene.json``).
"""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from hardware.sim.scenes import write_scene_file

DEPTH_SCALE = 0.001  # m per depth.png unit


def click_pixel(mask: np.ndarray) -> tuple[int, int]:
    """The (u, v) of ``mask`` farthest from its border: a pixel a person would click to point at the object."""
    padded = np.pad(mask.astype(np.uint8), 1)
    distance = cv2.distanceTransform(padded, cv2.DIST_L2, 5)[1:-1, 1:-1]
    v, u = np.unravel_index(int(np.argmax(distance)), distance.shape)
    return int(u), int(v)


def visible_objects(workcell, min_pixels: int = 20) -> list[dict]:
    """Ground-truth records of the objects the camera sees (at least ``min_pixels`` pixels)."""
    segmentation = workcell.segmentation()
    records = []
    for obj in workcell.objects:
        mask = segmentation == obj.id
        count = int(mask.sum())
        if count < min_pixels:
            continue
        rows, cols = np.nonzero(mask)
        records.append({
            "id": obj.id,
            "name": obj.name,
            "category": obj.category,
            "pose": np.round(workcell.object_pose(obj), 9).tolist(),
            "bbox": [int(cols.min()), int(rows.min()), int(cols.max()), int(rows.max())],
            "click": list(click_pixel(mask)),
            "pixels": count,
        })
    return records


def write_scene_files(workcell, out_dir: str | Path) -> dict[str, Path]:
    """Capture one frame and write rgb.png, depth.png, camera.json, objects.json and scene.json into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    frame = workcell.robot.camera.capture()
    paths = {name: out / name for name in ("rgb.png", "depth.png", "camera.json", "objects.json", "scene.json")}
    if not cv2.imwrite(str(paths["rgb.png"]), cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR)):
        raise OSError(f"{paths['rgb.png']}: cannot write image")
    depth_mm = np.clip(np.round(frame.depth / DEPTH_SCALE), 0, np.iinfo(np.uint16).max).astype(np.uint16)
    if not cv2.imwrite(str(paths["depth.png"]), depth_mm):
        raise OSError(f"{paths['depth.png']}: cannot write image")
    camera = {"width": frame.width, "height": frame.height, "K": frame.K.tolist(),
              "T_base_camera": np.round(frame.T_base_camera, 12).tolist(), "depth_scale": DEPTH_SCALE,
              "depth_noise": workcell.camera.noise, "stamp": frame.stamp}
    paths["camera.json"].write_text(json.dumps(camera, indent=2) + "\n")
    objects = {"scene": workcell.scene.name, "seed": workcell.seed, "objects": visible_objects(workcell)}
    paths["objects.json"].write_text(json.dumps(objects, indent=2) + "\n")
    write_scene_file(workcell.scene, paths["scene.json"])
    return paths

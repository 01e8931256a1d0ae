"""The hand-eye calibration file: where the camera sits in the robot base frame (``T_base_camera``).

Format (TOML, metres)::

    # Pose of the camera's optical frame (OpenCV convention: x right, y down,
    # z forward) in the robot base frame (z up, z = 0 the table top).
    [T_base_camera]
    matrix = [
      [1.0,  0.0,  0.0,  0.00],
      [0.0, -1.0,  0.0, -0.45],
      [0.0,  0.0, -1.0,  0.75],
      [0.0,  0.0,  0.0,  1.00],
    ]

or, as hand-eye tools (easy_handeye, MoveIt calibration) print it, instead of ``matrix``::

    translation = [0.0, -0.45, 0.75]            # m
    quaternion_xyzw = [1.0, 0.0, 0.0, 0.0]

``T_base_camera`` maps points in the camera frame to the base frame (the
project's ``T_a_b`` rule). Other top-level tables (notes, the date, the
method) are ignored; unknown keys inside ``[T_base_camera]`` are errors, so a
typo cannot silently fall back to something else.
"""
from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from hardware.errors import HardwareError, HardwareReason

ROTATION_TOLERANCE = 1e-3  # |R^T R - I| and |det R - 1| allowed from rounding in a hand-written file
KEYS = {"matrix", "translation", "quaternion_xyzw"}


def _bad(path: Path, what: str) -> HardwareError:
    return HardwareError(HardwareReason.BAD_CALIBRATION, f"{path}: {what} (see hardware/kinova/calibration.py for the format)")


def _rotation_from_quaternion(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _numbers(path: Path, value, shape: tuple[int, ...], name: str) -> np.ndarray:
    try:
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise _bad(path, f"{name} must be numbers") from None
    if array.shape != shape:
        raise _bad(path, f"{name} has shape {array.shape}, expected {shape}")
    if not np.all(np.isfinite(array)):
        raise _bad(path, f"{name} contains NaN or infinity")
    return array


def load_calibration(path: str | Path) -> np.ndarray:
    """The 4x4 T_base_camera of a calibration file; HardwareError('bad_calibration', one line) otherwise."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise HardwareError(HardwareReason.BAD_CALIBRATION, f"{path}: no such calibration file (its format: docs/kinova.md)") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise HardwareError(HardwareReason.BAD_CALIBRATION, f"{path}: cannot read the calibration file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise _bad(path, f"not valid TOML ({exc})") from None
    table = data.get("T_base_camera")
    if not isinstance(table, dict):
        raise _bad(path, "no [T_base_camera] table")
    unknown = set(table) - KEYS
    if unknown:
        raise _bad(path, f"unknown key(s) in [T_base_camera]: {', '.join(sorted(unknown))}")
    if "matrix" in table:
        if {"translation", "quaternion_xyzw"} & set(table):
            raise _bad(path, "give either matrix or translation + quaternion_xyzw, not both")
        T = _numbers(path, table["matrix"], (4, 4), "matrix")
        if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
            raise _bad(path, f"matrix last row is {T[3].tolist()}, expected [0, 0, 0, 1]")
    elif {"translation", "quaternion_xyzw"} <= set(table):
        t = _numbers(path, table["translation"], (3,), "translation")
        q = _numbers(path, table["quaternion_xyzw"], (4,), "quaternion_xyzw")
        if abs(np.linalg.norm(q) - 1.0) > ROTATION_TOLERANCE:
            raise _bad(path, f"quaternion_xyzw has norm {np.linalg.norm(q):.4f}, expected 1 (order x, y, z, w)")
        T = np.eye(4)
        T[:3, :3] = _rotation_from_quaternion(q)
        T[:3, 3] = t
    else:
        raise _bad(path, "[T_base_camera] needs matrix, or translation and quaternion_xyzw")
    R = T[:3, :3]
    if np.max(np.abs(R.T @ R - np.eye(3))) > ROTATION_TOLERANCE or abs(np.linalg.det(R) - 1.0) > ROTATION_TOLERANCE:
        raise _bad(path, "the rotation part is not a rotation (orthonormal, determinant +1)")
    return T


def write_calibration(path: str | Path, T_base_camera: np.ndarray, comment: str = "") -> Path:
    """Write ``T_base_camera`` (4x4) in the matrix form that :func:`load_calibration` reads."""
    T = np.asarray(T_base_camera, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError(f"T_base_camera must be a finite 4x4 matrix, got shape {T.shape}")
    rows = ",\n".join("  [" + ", ".join(repr(float(x)) for x in row) + "]" for row in T)
    header = "".join(f"# {line}\n" for line in comment.splitlines())
    path = Path(path)
    path.write_text(f"{header}# Camera optical frame (x right, y down, z forward) in the robot base frame, metres.\n"
                    f"[T_base_camera]\nmatrix = [\n{rows},\n]\n")
    return path

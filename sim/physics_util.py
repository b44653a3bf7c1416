"""Small helpers shared by the dm_control simulations (fingertip and hand models).

Import this module before dm_control: ``select_gl_backend`` must run before
dm_control picks its OpenGL backend, which happens on import.
"""
from __future__ import annotations

import ctypes.util
import os

import numpy as np


def select_gl_backend() -> str:
    """Choose offscreen rendering: OSMesa when its library is installed, otherwise none.

    Without this, dm_control tries GLFW first and warns about a missing
    X display on every headless import.  A user's MUJOCO_GL is respected.
    """
    if "MUJOCO_GL" not in os.environ:
        os.environ["MUJOCO_GL"] = "osmesa" if ctypes.util.find_library("OSMesa") else "disable"
    if os.environ["MUJOCO_GL"] == "osmesa":
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    return os.environ["MUJOCO_GL"]


select_gl_backend()


def yaw_and_tilt(quaternions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation about the world vertical axis (unwrapped over time) and tilt of the body's z axis.

    ``quaternions``: (T, 4) MuJoCo (w, x, y, z) orientations of one body over time.
    Yaw is the heading of the body's x axis projected on the horizontal plane;
    tilt is the angle between the body's z axis and the world's.
    """
    q = np.atleast_2d(np.asarray(quaternions, dtype=float))
    w, x, y, z = q.T
    r00 = 1 - 2 * (y * y + z * z)
    r10 = 2 * (x * y + w * z)
    r22 = 1 - 2 * (x * x + y * y)
    yaw = np.unwrap(np.arctan2(r10, r00))
    tilt = np.arccos(np.clip(r22, -1.0, 1.0))
    return yaw, tilt


def euler_zyx(quaternions: np.ndarray) -> np.ndarray:
    """(T, 3) rotation angles about x, y and z (Z-Y-X Euler angles; z unwrapped over time)."""
    q = np.atleast_2d(np.asarray(quaternions, dtype=float))
    w, x, y, z = q.T
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.unwrap(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    return np.column_stack([roll, pitch, yaw])


def mean_rate(t: np.ndarray, values: np.ndarray, start_s: float, end_s: float) -> float:
    """Least-squares slope of ``values`` over t in [start_s, end_s) (NaN if fewer than 2 samples)."""
    inside = (t >= start_s) & (t < end_s)
    if inside.sum() < 2:
        return float("nan")
    return float(np.polyfit(t[inside], values[inside], 1)[0])


def write_contact_log(path, subject: str, condition: str, touch_n: np.ndarray, rate_hz: float,
                      fingers=("thumb", "index", "middle", "ring"), object_diameter_mm: float = 65.0,
                      fsr_threshold_n: float | None = None, extra_metadata: dict | None = None,
                      compression: str = "zstd", encoding: str = "json"):
    """Write simulated fingertip contact forces as a rotate run (``/fsr``) in the raw data contract.

    Written to a temporary name and renamed, so a killed run leaves no half file.
    Returns the ``RunFile`` to read it back with ``pipeline.rawio.read_run``.
    """
    from pathlib import Path

    from pipeline.atomic import atomic_path
    from pipeline.layout import RunFile
    from pipeline.rawio import RunWriter

    path = Path(path)
    metadata = {"subject": subject, "task": "rotate", "condition": condition, "run": "1",
                "object_diameter_mm": f"{object_diameter_mm:g}", **(extra_metadata or {})}
    if fsr_threshold_n is not None:
        metadata["fsr_threshold"] = f"{fsr_threshold_n:g}"
    with atomic_path(path) as temporary, RunWriter(temporary, compression=compression, encoding=encoding) as writer:
        writer.metadata(metadata)
        writer.samples("/fsr", 0, rate_hz, list(fingers), ["N"] * len(fingers), np.asarray(touch_n, dtype=float))
    return RunFile(path, subject, "rotate", condition, 1)

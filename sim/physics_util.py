"""Small helpers shared by the dm_control simulations (fingertip and hand models).

Import this module before dm_control: ``select_gl_backend`` must run before
dm_control picks its OpenGL backend, which happens on import.  It is the one
place the backend is chosen; every simulation module imports this one first.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

# MUJOCO_GL values that mean "no OpenGL": dm_control's own spelling and ours.
NO_GL = ("disable", "disabled", "off", "false", "0")


def _function(library: str, name: str, restype, *argtypes):
    """``name`` of the shared library ``library`` (found as PyOpenGL finds it) with its C signature,
    or None when the library is absent, will not load or lacks it."""
    path = ctypes.util.find_library(library)
    try:
        function = getattr(ctypes.CDLL(path), name) if path else None
    except (OSError, AttributeError):
        return None
    if function is not None:
        function.restype, function.argtypes = restype, list(argtypes)
    return function


def _osmesa_works() -> bool:
    """OSMesa loads and gives an offscreen context (what dm_control's osmesa backend asks of it)."""
    create = _function("OSMesa", "OSMesaCreateContextExt", ctypes.c_void_p, *[ctypes.c_int] * 4, ctypes.c_void_p)
    context = create(0x1908, 24, 0, 0, None) if create else None  # OSMESA_RGBA (= GL_RGBA), 24-bit depth
    if context:
        _function("OSMesa", "OSMesaDestroyContext", None, ctypes.c_void_p)(context)
    return bool(context)


def _egl_works() -> bool:
    """EGL loads and lists at least one device (dm_control's egl backend renders on a device)."""
    lookup = _function("EGL", "eglGetProcAddress", ctypes.c_void_p, ctypes.c_char_p)
    address = lookup(b"eglQueryDevicesEXT") if lookup else None
    if not address:
        return False
    query = ctypes.CFUNCTYPE(ctypes.c_uint, ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(ctypes.c_int))(address)
    devices, count = (ctypes.c_void_p * 4)(), ctypes.c_int(0)
    return bool(query(4, devices, ctypes.byref(count))) and count.value > 0


def _probe() -> str:
    return "osmesa" if _osmesa_works() else "egl" if _egl_works() else "disable"


def _probe_in_a_child() -> str:
    """``_probe`` in a fresh interpreter: a GL context made here would leave Mesa's threads and
    locks in every worker forked later (they then wait forever on the first render)."""
    done = subprocess.run([sys.executable, "-c", "from sim.physics_util import _probe; print(_probe())"],
                          capture_output=True, text=True, cwd=Path(__file__).resolve().parents[1],
                          env={**os.environ, "MUJOCO_GL": "disable"})  # the child must not probe itself on import
    answer = done.stdout.strip()
    return answer if done.returncode == 0 and answer in ("osmesa", "egl") else "disable"


def select_gl_backend() -> str:
    """Choose offscreen rendering by probing what works: OSMesa, else EGL, else none ("disable").

    Without this, dm_control tries GLFW first and warns about a missing X display on
    every headless import, and a backend named but not installed fails on import
    (dm_control's "'NoneType' object has no attribute 'glGetError'").  A user's
    MUJOCO_GL is respected.  Without a backend the filmstrips are drawn from the
    simulated state (``sim.render``).
    """
    if "MUJOCO_GL" not in os.environ:
        os.environ["MUJOCO_GL"] = _probe_in_a_child()
    if os.environ["MUJOCO_GL"] in ("osmesa", "egl"):
        os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])
    return os.environ["MUJOCO_GL"]


def gl_available() -> bool:
    """Whether the chosen backend renders at all (False: filmstrips fall back to a drawn top view)."""
    return select_gl_backend() not in NO_GL


select_gl_backend()


def yaw_and_tilt(quaternions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation about the world vertical axis since the first sample, and tilt of the body's z axis.

    ``quaternions``: (T, 4) MuJoCo (w, x, y, z) orientations of one body over time.
    Yaw is the heading of the body's x axis projected on the horizontal plane, unwrapped sample
    to sample (the body turns less than π between samples) and counted from 0 at the first;
    tilt is the angle between the body's z axis and the world's.
    """
    q = np.atleast_2d(np.asarray(quaternions, dtype=float))
    w, x, y, z = q.T
    r00 = 1 - 2 * (y * y + z * z)
    r10 = 2 * (x * y + w * z)
    r22 = 1 - 2 * (x * x + y * y)
    heading = np.arctan2(r10, r00)
    yaw = np.concatenate([[0.0], np.cumsum(np.angle(np.exp(1j * np.diff(heading))))]) if len(heading) else heading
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

"""Offscreen filmstrips of a simulation (MUJOCO_GL=osmesa with Debian's libosmesa6, or egl).

Rendering is optional: where no OpenGL backend works, ``FrameGrabber`` records
why and grabs nothing, and the stages say so in their outputs instead of failing.
"""
from __future__ import annotations

import os

from . import physics_util  # noqa: F401  (selects the GL backend before dm_control loads)

import matplotlib

matplotlib.use("Agg")
from matplotlib.figure import Figure  # noqa: E402
import numpy as np  # noqa: E402

from pipeline.stage import figure_png  # noqa: E402


class FrameGrabber:
    """Call with a dm_control Physics to grab one RGB frame from ``camera``; ``error`` says why not."""

    def __init__(self, width: int = 320, height: int = 240, camera: str = "oblique"):
        self.width, self.height, self.camera = width, height, camera
        self.error = "" if os.environ.get("MUJOCO_GL") not in ("disable", "off", "false", "0") else \
            "no OpenGL backend (install libosmesa6 or set MUJOCO_GL=egl)"
        self._physics = None

    def __call__(self, physics):
        if self.error:
            return None
        try:
            frame = physics.render(height=self.height, width=self.width, camera_id=self.camera)
        except Exception as exc:  # noqa: BLE001 - any GL failure means "no filmstrip", never a failed stage
            self.error = f"offscreen rendering failed ({type(exc).__name__}: {str(exc).splitlines()[0][:160]})"
            return None
        self._physics = physics
        return np.array(frame)

    def close(self) -> None:
        """Free the OpenGL and MuJoCo render contexts (avoids teardown noise at exit)."""
        if self._physics is not None:
            contexts = getattr(self._physics, "_contexts", None)
            if contexts:
                self._physics._free_rendering_contexts()
            self._physics = None


def filmstrip_png(frames: list[tuple[float, np.ndarray]], title: str = "") -> bytes:
    """One row of frames labelled with their simulated time, as PNG bytes."""
    frames = [(t, f) for t, f in frames if f is not None]
    if not frames:
        raise ValueError("no frames to show")
    figure = Figure(figsize=(2.4 * len(frames), 2.2))
    axes = figure.subplots(1, len(frames), squeeze=False)
    for axis, (t, frame) in zip(axes[0], frames):
        axis.imshow(frame)
        axis.set_title(f"t = {t:.1f} s", fontsize=9)
        axis.axis("off")
    if title:
        figure.suptitle(title, fontsize=10)
    figure.tight_layout()
    return figure_png(figure, dpi=100)

"""Filmstrips of a simulation: MuJoCo's offscreen render, or a top view drawn from the simulated state.

The OpenGL backend is chosen once, in ``sim.physics_util`` (OSMesa, EGL or none).
Where none works (or a render fails), ``FrameGrabber`` draws each frame with
matplotlib from the model and its state instead: every geom seen from above
(the object's outline and the mark on its top face, the fingertips) and the
contact forces as arrows, so a report is complete on a machine without OpenGL.
``FrameGrabber.renderer`` says which of the two made the frames.
"""
from __future__ import annotations

import os

from . import physics_util  # (selects the GL backend before dm_control loads)

import matplotlib

matplotlib.use("Agg")
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from pipeline.stage import figure_png  # noqa: E402

TOP_VIEW = "matplotlib top view of the simulated state"
# Arrow length per newton of contact force in the top view (m/N): a 1 N grip is 1 cm long.
_ARROW_M_PER_N = 0.01


def top_view(physics, width: int = 320, height: int = 240, span_m: float = 0.08) -> np.ndarray:
    """RGB frame of ``physics`` seen from above (x right, y up), ``span_m`` either side of the origin.

    Drawn from the model and its state alone, no OpenGL: cylinders, spheres and capsules as
    circles, boxes as their rotated rectangles, in their colours and from the bottom up;
    each contact's force on its lower-numbered geom as an arrow of its horizontal part (the
    object is defined before the fingertips, so the arrows are their pushes on it).
    """
    model, data = physics.model.ptr, physics.data.ptr
    figure = Figure(figsize=(width / 100, height / 100), dpi=100)
    canvas = FigureCanvasAgg(figure)
    axis = figure.add_axes((0, 0, 1, 1))
    axis.set_xlim(-span_m * width / height, span_m * width / height)
    axis.set_ylim(-span_m, span_m)
    axis.set_aspect("equal")
    axis.axis("off")
    axis.add_patch(Polygon([(-1, -1), (1, -1), (1, 1), (-1, 1)], color=(0.8, 0.82, 0.84), zorder=0))
    round_types = {int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CYLINDER),
                   int(mujoco.mjtGeom.mjGEOM_CAPSULE), int(mujoco.mjtGeom.mjGEOM_ELLIPSOID)}
    for g in np.argsort(data.geom_xpos[:, 2], kind="stable"):
        rgba, kind = model.geom_rgba[g], int(model.geom_type[g])
        if rgba[3] == 0:
            continue
        centre, size, zorder = data.geom_xpos[g, :2], model.geom_size[g], 1 + 0.01 * float(data.geom_xpos[g, 2])
        if kind in round_types:
            axis.add_patch(Circle(tuple(centre), float(size[0]), color=tuple(rgba), zorder=zorder))
        elif kind == int(mujoco.mjtGeom.mjGEOM_BOX):
            axes = data.geom_xmat[g].reshape(3, 3)[:2, :2]  # columns: the box's x and y axes, seen from above
            corners = [centre + axes @ (sx * size[0], sy * size[1]) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
            axis.add_patch(Polygon(corners, color=tuple(rgba), zorder=zorder))
    force = np.zeros(6)
    for k in range(data.ncon):
        contact = data.contact[k]
        mujoco.mj_contactForce(model, data, k, force)
        world = contact.frame.reshape(3, 3).T @ force[:3]  # mj_contactForce: the force on geom2
        if contact.geom1 < contact.geom2:
            world = -world
        if np.linalg.norm(world[:2]) > 1e-6:
            axis.annotate("", xy=tuple(contact.pos[:2] + _ARROW_M_PER_N * world[:2]), xytext=tuple(contact.pos[:2]),
                          arrowprops={"arrowstyle": "->", "color": "crimson", "lw": 1.5}, zorder=10)
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[:, :, :3].copy()


class FrameGrabber:
    """Call with a dm_control Physics to grab one RGB frame from ``camera``.

    With an OpenGL backend the frame is MuJoCo's render; without one, or once a render
    fails, it is ``top_view``.  ``renderer`` names what made the frames (and why a render
    could not be used).
    """

    def __init__(self, width: int = 320, height: int = 240, camera: str = "oblique"):
        self.width, self.height, self.camera = width, height, camera
        backend = os.environ.get("MUJOCO_GL", "")
        self.renderer = f"MuJoCo offscreen render ({backend})" if physics_util.gl_available() else \
            f"{TOP_VIEW} (no OpenGL backend: install libosmesa6 or set MUJOCO_GL=egl for MuJoCo's render)"
        self._physics = None

    def __call__(self, physics):
        if self.renderer.startswith(TOP_VIEW):
            return top_view(physics, self.width, self.height)
        try:
            frame = physics.render(height=self.height, width=self.width, camera_id=self.camera)
        except Exception as exc:  # noqa: BLE001 - any GL failure means "draw it instead", never a failed stage
            self.renderer = (f"{TOP_VIEW} (offscreen rendering failed: {type(exc).__name__}: "
                             f"{str(exc).splitlines()[0][:160] if str(exc) else ''})")
            return top_view(physics, self.width, self.height)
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

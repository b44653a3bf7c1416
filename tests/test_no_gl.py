"""Without OpenGL: every ``fingergait stage NAME`` runs on its own, in a fresh process, on a machine
whose OSMesa and EGL libraries cannot be loaded, and the filmstrips are drawn from the simulated
state instead of being left out.

The libraries are hidden for real, not by an environment switch: each stage runs in its own user and
mount namespace (``unshare``) in which /dev/null is bind-mounted over every libOSMesa and libEGL
file that ldconfig lists, so the dynamic loader finds the names and fails to load them, as on a
machine where they were never installed.  The top view itself is checked against the geometry of
the fingertip model (sim.fingertip_model): the mark on the object's top face points along its yaw.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fingergait.stages import STAGES
from small_study import tiny_run

FINGERGAIT = Path(sys.executable).parent / "fingergait"
# Bind /dev/null over every file of the GL libraries the loader knows, then run the command.
HIDE_GL = r"""
for f in $(ldconfig -p | awk '$1 ~ /^lib(OSMesa|EGL)[.]so/ {print $NF}'); do
  mount --bind /dev/null "$(readlink -f "$f")" || exit 97
done
exec "$@"
"""


def without_gl(command: list[str], **kwargs) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    result = subprocess.run(["unshare", "--user", "--map-root-user", "--mount", "sh", "-c", HIDE_GL, "sh", *command],
                            capture_output=True, text=True, env=env, **kwargs)
    assert result.returncode != 97, f"could not hide the GL libraries: {result.stderr}"
    return result


def test_the_probe_finds_no_backend_when_the_libraries_are_hidden():
    probe = [sys.executable, "-c", "from sim import physics_util; print(physics_util.select_gl_backend())"]
    assert without_gl(probe).stdout.split() == ["disable"]
    # The same probe, with the libraries in place, picks one (this machine has OSMesa: setup.sh --test).
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    assert subprocess.run(probe, capture_output=True, text=True, env=env).stdout.split()[0] in ("osmesa", "egl")


def test_every_stage_runs_alone_without_gl_and_the_report_has_drawn_filmstrips(tmp_path_factory, tmp_path):
    shared = tiny_run(tmp_path_factory)
    study, params = shared / "raw", shared / "tiny.yaml"
    out = tmp_path / "out"
    for name in STAGES:  # pipeline order: each reads what the ones before it wrote
        raw = [] if name in ("cpg", "fingertip", "disturbance", "size_sweep") else ["--raw", str(study)]
        result = without_gl([str(FINGERGAIT), "stage", name, *raw, "--out", str(out), "--params", str(params)])
        assert result.returncode == 0, f"stage {name}: {result.stderr[-2000:]}"
        assert "Traceback" not in result.stderr, f"stage {name}: {result.stderr[-2000:]}"
    details = json.loads((out / "derived" / "sim" / "A_d65" / "details.json").read_text())
    assert details["filmstrip"] == "figures/filmstrip.png"
    assert details["filmstrip_renderer"].startswith("matplotlib top view of the simulated state (no OpenGL backend")
    assert (out / "derived" / "sim" / "A_d65" / "figures" / "filmstrip.png").read_bytes()[:4] == b"\x89PNG"
    index = (out / "reports" / "index.html").read_text()
    assert "Filmstrip drawn by: matplotlib top view of the simulated state" in index
    assert "not rendered" not in index


def test_top_view_draws_the_object_mark_along_its_yaw():
    from sim.fingertip_model import FingertipPhysics, ModelSpec
    from sim.render import top_view

    spec = ModelSpec()
    yaw = 2.0  # rad: the mark (a stripe from the centre to the rim along the object's x axis) points here
    sim = FingertipPhysics.of(spec)
    sim.bind(sim.mjcf_model.find("joint", "object")).qpos[3:] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    sim.forward()
    width, height, span = 320, 240, 0.08
    frame = top_view(sim, width, height, span)
    assert frame.shape == (height, width, 3) and frame.dtype == np.uint8

    def pixel(x_m, y_m):
        column = int((x_m + span * width / height) / (2 * span * width / height) * width)
        row = int((span - y_m) / (2 * span) * height)
        return frame[row, column].astype(int)

    centre = sim.object_position()[:2]
    mark = (0.2 * 255, 0.2 * 255, 0.25 * 255)  # object_mark's rgba
    body = (0.85 * 255, 0.55 * 255, 0.2 * 255)  # the object's rgba
    along, against = (centre + 0.5 * spec.object_radius * np.array([np.cos(a), np.sin(a)]) for a in (yaw, yaw + np.pi))
    np.testing.assert_allclose(pixel(*along), mark, atol=3)
    np.testing.assert_allclose(pixel(*against), body, atol=3)
    # The fingertips (spheres at their home points) are drawn in their colour.
    tip = sim.tip_positions()[0, :2]
    np.testing.assert_allclose(pixel(*tip), (0.3 * 255, 0.45 * 255, 0.8 * 255), atol=3)

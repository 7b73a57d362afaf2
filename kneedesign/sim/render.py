"""Offscreen snapshot of a robot state on its slope (MuJoCo Renderer; MUJOCO_GL=egl if unset).

Gravity is rotated rather than the floor, so a plain camera would show a level floor. The snapshot
camera is rolled to the true vertical instead (its image "up" is -g) and looks along the slope's
level axis, so the floor appears inclined by the slope angle, as on a real tilt table.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # must precede the first `import mujoco` to take effect

import math  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from kneedesign.errors import InputFileError  # noqa: E402


def _camera_axes(gravity: np.ndarray, floor_normal: np.ndarray, azimuth_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """Unit viewing direction and image-up vector for the slope view."""
    up = -gravity / np.linalg.norm(gravity)
    axis = np.cross(floor_normal, up)  # level line of the slope
    if np.linalg.norm(axis) < 1e-9:  # flat: any side view
        axis = np.array([math.cos(azimuth_rad), math.sin(azimuth_rad), 0.0])
    view = axis / np.linalg.norm(axis)
    # Look slightly down on the robot (15 deg below the true horizontal).
    view = np.cos(0.26) * view - np.sin(0.26) * up
    view /= np.linalg.norm(view)
    img_up = up - (up @ view) * view
    return view, img_up / np.linalg.norm(img_up)


def render_snapshot(model_path: Path, qpos: np.ndarray, gravity: np.ndarray, path: Path, width: int = 960,
                    height: int = 720, distance_m: float = 2.2) -> Path:
    """Render the state ``qpos`` of the MJCF at ``model_path`` seen along the slope; write a PNG."""
    try:
        spec = mujoco.MjSpec.from_file(str(model_path))
    except ValueError as exc:
        raise InputFileError(f"{model_path}: {str(exc).splitlines()[0]}") from exc
    probe = spec.compile()
    data = mujoco.MjData(probe)
    data.qpos[:] = qpos
    mujoco.mj_forward(probe, data)
    lookat = data.subtree_com[0].copy()
    floor = [g for g in range(probe.ngeom) if probe.geom_bodyid[g] == 0 and probe.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
    normal = data.geom_xmat[floor[0]].reshape(3, 3)[:, 2] if floor else np.array([0.0, 0.0, 1.0])
    view, img_up = _camera_axes(np.asarray(gravity, float), normal, azimuth_rad=-math.pi / 2)
    x_axis = np.cross(view, img_up)  # camera looks along -z: z = -view, x = y cross z
    spec.worldbody.add_camera(name="kneedesign_slope_view", pos=lookat - distance_m * view,
                              xyaxes=np.concatenate([x_axis, img_up]))
    model = spec.compile()
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_forward(model, data)
    try:
        with mujoco.Renderer(model, height=height, width=width) as renderer:
            renderer.update_scene(data, camera="kneedesign_slope_view")
            pixels = renderer.render()
    except mujoco.FatalError:
        # MuJoCo picks its GL backend when first imported; if that happened before MUJOCO_GL=egl was
        # set (e.g. a window-system backend on a headless machine), render in a fresh process.
        return _render_in_subprocess(model_path, qpos, gravity, path, width, height, distance_m)
    import matplotlib.image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp.png")
    matplotlib.image.imsave(tmp, pixels)
    os.replace(tmp, path)
    return path


def _render_in_subprocess(model_path, qpos, gravity, path, width, height, distance_m) -> Path:
    import subprocess
    import sys
    import tempfile

    from kneedesign.errors import KneedesignError

    with tempfile.TemporaryDirectory() as tmp:
        state = Path(tmp) / "state.npz"
        np.savez(state, qpos=np.asarray(qpos, float), gravity=np.asarray(gravity, float))
        env = dict(os.environ, MUJOCO_GL="egl")
        cmd = [sys.executable, "-m", "kneedesign.sim.render", str(model_path), str(state), str(path),
               str(width), str(height), str(distance_m)]
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise KneedesignError(f"offscreen rendering failed (MUJOCO_GL=egl): {last}")
    return Path(path)


if __name__ == "__main__":
    import sys

    _model, _state, _out, _w, _h, _d = sys.argv[1:7]
    _npz = np.load(_state)
    render_snapshot(Path(_model), _npz["qpos"], _npz["gravity"], Path(_out), int(_w), int(_h), float(_d))

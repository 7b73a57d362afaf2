"""Offscreen snapshot of a robot state on its slope (MuJoCo Renderer; MUJOCO_GL=egl if unset, see offscreen.py).

Gravity is rotated rather than the floor, so a plain camera would show a level floor. The snapshot
camera is rolled to the true vertical instead (its image "up" is -g) and looks along the slope's
level axis, so the floor appears inclined by the slope angle, as on a real tilt table.
"""

from __future__ import annotations

import os
import math
from pathlib import Path

import mujoco
import numpy as np

from kneedesign.errors import InputFileError, KneedesignError
from kneedesign.fsutil import replacing, write_bytes
from kneedesign.offscreen import use_offscreen_gl
from kneedesign.sim.ground import install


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


def _scene_spec(model_path: Path, terrain=None) -> mujoco.MjSpec:
    try:
        spec = mujoco.MjSpec.from_file(str(model_path))
    except ValueError as exc:
        raise InputFileError(f"{model_path}: {str(exc).splitlines()[0]}") from exc
    if terrain is not None:  # (terrain, seed)
        install(spec, terrain[0], terrain[1])
    return spec


def render_snapshot(model_path: Path, qpos: np.ndarray, gravity: np.ndarray, path: Path, width: int = 960,
                    height: int = 720, distance_m: float = 2.2, terrain=None) -> Path:
    """Render the state ``qpos`` of the MJCF at ``model_path`` (on ``terrain``: (terrain, seed), default
    its floor) seen along the slope; write a PNG."""
    use_offscreen_gl()
    if terrain is not None and terrain[0].hfield:  # the subprocess fallback knows no terrain
        (frame,) = _render_frames(model_path, qpos[None], gravity, width, height, distance_m, terrain)
        write_bytes(Path(path), _png_bytes(frame))
        return Path(path)
    spec = _scene_spec(model_path)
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
        # The backend in force cannot make a context (e.g. the user's MUJOCO_GL names a window-system
        # backend on a headless machine): render in a fresh process with EGL.
        return _render_in_subprocess(model_path, qpos, gravity, path, width, height, distance_m)
    import matplotlib.image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with replacing(path, ".tmp.png") as tmp:
        matplotlib.image.imsave(tmp, pixels)
    return path


def _render_in_subprocess(model_path, qpos, gravity, path, width, height, distance_m) -> Path:
    import subprocess
    import sys
    import tempfile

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


def _view(model: mujoco.MjModel, data: mujoco.MjData, gravity: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    floor = [g for g in range(model.ngeom) if model.geom_bodyid[g] == 0
             and model.geom_type[g] in (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_HFIELD)]
    normal = data.geom_xmat[floor[0]].reshape(3, 3)[:, 2] if floor else np.array([0.0, 0.0, 1.0])
    return _camera_axes(np.asarray(gravity, float), normal, azimuth_rad=-math.pi / 2)


def _render_frames(model_path: Path, qpos: np.ndarray, gravity: np.ndarray, width: int, height: int,
                   distance_m: float, terrain=None) -> list[np.ndarray]:
    """RGB frames ((height, width, 3) uint8) of the states ``qpos`` ((F, nq)) from a camera that follows
    the robot's CoM along the slope view."""
    use_offscreen_gl()
    spec = _scene_spec(model_path, terrain)
    probe = spec.compile()
    data = mujoco.MjData(probe)
    data.qpos[:] = qpos[0]
    mujoco.mj_forward(probe, data)
    view, img_up = _view(probe, data, gravity)
    spec.worldbody.add_camera(name="kneedesign_follow", pos=[0.0, 0.0, 0.0],
                              xyaxes=np.concatenate([np.cross(view, img_up), img_up]))
    model = spec.compile()
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "kneedesign_follow")
    data = mujoco.MjData(model)
    frames = []
    try:
        with mujoco.Renderer(model, height=height, width=width) as renderer:
            for q in qpos:
                data.qpos[:] = q
                mujoco.mj_forward(model, data)
                model.cam_pos[cam] = data.subtree_com[0] - distance_m * view
                mujoco.mj_forward(model, data)
                renderer.update_scene(data, camera=cam)
                frames.append(renderer.render().copy())
    except mujoco.FatalError as exc:
        raise KneedesignError(f"offscreen rendering failed (set MUJOCO_GL=egl before starting): {exc}") from None
    return frames


def _png_bytes(frame: np.ndarray) -> bytes:
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(frame).save(buf, format="PNG")
    return buf.getvalue()


def _gif_bytes(frames: list[np.ndarray], fps: float) -> bytes:
    """An animated GIF (Pillow), looping, ``fps`` frames per second."""
    import io

    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    buf = io.BytesIO()
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)
    return buf.getvalue()


def _mp4_bytes(frames: list[np.ndarray], fps: int) -> bytes:
    """An H.264 MP4 (PyAV's libx264, yuv420p: plays in browsers, players and slide decks) at ``fps``.
    One encoder thread, so the same frames give the same bytes."""
    import io

    import av

    buf = io.BytesIO()
    height, width = frames[0].shape[:2]
    with av.open(buf, mode="w", format="mp4") as container:
        stream = container.add_stream("libx264", rate=fps)
        stream.width, stream.height = width, height
        stream.pix_fmt = "yuv420p"
        stream.thread_count = 1
        stream.options = {"crf": "20", "preset": "medium"}
        for frame in frames:
            container.mux(stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")))
        container.mux(stream.encode(None))
    return buf.getvalue()


VIDEO_SUFFIXES = (".mp4", ".gif")


def render_video(model_path: Path, t_s: np.ndarray, qpos: np.ndarray, gravity: np.ndarray, paths,
                 fps: int = 25, width: int = 480, height: int = 360, distance_m: float = 2.2, terrain=None,
                 gif_fps: float = 12.5) -> list[Path]:
    """Videos of a run (sampled states ``qpos`` at times ``t_s``) with the camera following the robot
    (MuJoCo offscreen), rendered once and written to each of ``paths`` by its suffix: ``.mp4`` (H.264
    at ``fps`` frames per simulated second, real time) or ``.gif`` (every k-th frame, about ``gif_fps``).
    Each file is written atomically."""
    paths = [Path(p) for p in ([paths] if isinstance(paths, (str, Path)) else paths)]
    for p in paths:
        if p.suffix.lower() not in VIDEO_SUFFIXES:
            raise ValueError(f"video path {p}: suffix must be one of {', '.join(VIDEO_SUFFIXES)}")
    t_s = np.asarray(t_s, float)
    times = np.arange(t_s[0], t_s[-1] + 1e-9, 1.0 / fps)
    idx = np.clip(np.searchsorted(t_s, times), 0, len(t_s) - 1)
    frames = _render_frames(model_path, np.asarray(qpos)[idx], gravity, width, height, distance_m, terrain)
    step = max(1, round(fps / gif_fps))
    for p in paths:
        data = _mp4_bytes(frames, fps) if p.suffix.lower() == ".mp4" else _gif_bytes(frames[::step], fps / step)
        write_bytes(p, data)
    return paths


if __name__ == "__main__":
    import sys

    _model, _state, _out, _w, _h, _d = sys.argv[1:7]
    _npz = np.load(_state)
    render_snapshot(Path(_model), _npz["qpos"], _npz["gravity"], Path(_out), int(_w), int(_h), float(_d))

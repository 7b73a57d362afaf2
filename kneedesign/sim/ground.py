"""The ground under the robot, as the scenario engine measures it: the rotated-gravity floor plane or
a :mod:`kneedesign.sim.terrain` heightfield installed in the model (issue 14, section 3).

:func:`install` puts a terrain into an MjSpec (``terrain.add_to_spec``) and records it, with its
seed and frame, in a text element of the model, so that a compiled model carries its ground:
:func:`model_ground` rebuilds the :class:`PlaneGround` or :class:`FieldGround` from it. The engine
scores on it: heights above the ground (the CoG height), the base tilt, "uphill", the contacts'
normal forces, and the start pose.

Heightfield conventions (those of :mod:`kneedesign.sim.terrain`): world z up, the climb direction
+x. The robot starts above the origin on the plane fitted to the terrain within
:data:`START_RADIUS_M` (raised to the terrain's highest point there), aligned with it and yawed by
the case's heading (heading 0 faces +x). A case's slope and tilt-table ramp rotate gravity on top
(uphill +x). With ``slope_frame`` the terrain's constant incline is left to that gravity rotation
too (much cheaper for MuJoCo; see :mod:`kneedesign.sim.terrain`).
"""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np

from kneedesign.sim import terrain as T

TEXT_NAME = "kneedesign_ground"
"""MJCF text element in which :func:`install` records the terrain of a model."""
NORMAL_RADIUS_M = 0.15
"""The ground normal is that of the mean slope over +-this [m] (terrain.normal_at's radius), so that
a slab edge or a bump under a foot does not read as a wall."""
START_RADIUS_M = 0.6
"""Radius around the start over which the start plane is fitted [m] (ANYmal's footprint)."""


class PlaneGround:
    """The floor plane (a slope rotates gravity): heights along its normal."""

    hfield = False
    incline_rad = 0.0

    def __init__(self, point: np.ndarray, normal: np.ndarray):
        self.point = np.asarray(point, float)
        self.n = np.asarray(normal, float)

    def normal_at(self, p: np.ndarray) -> np.ndarray:
        return np.broadcast_to(self.n, np.shape(p)).copy()

    def cos_tilt(self, zaxis: np.ndarray, p: np.ndarray) -> np.ndarray:
        """Cosine of the angle between unit vectors ``zaxis`` (K, 3) and the ground normal under ``p``."""
        return zaxis @ self.n

    def height_above(self, p: np.ndarray) -> np.ndarray:
        return (np.asarray(p, float) - self.point) @ self.n

    def uphill(self, heading_rad: float) -> np.ndarray:
        """Unit climb direction in the floor plane (gravity's uphill, at -heading from +x)."""
        u = np.array([math.cos(heading_rad), -math.sin(heading_rad), 0.0])
        u -= (u @ self.n) * self.n
        return u / np.linalg.norm(u)


class FieldGround:
    """A heightfield terrain: MuJoCo's triangulated surface (terrain.height_at), normals smoothed over
    :data:`NORMAL_RADIUS_M`, heights measured along that normal (the distance to the local tangent plane)."""

    hfield = True

    def __init__(self, terrain, seed: int, slope_frame: bool = False):
        self.terrain, self.seed, self.slope_frame = terrain, int(seed), bool(slope_frame)
        self.heights, _ = T.heightmap(terrain, seed, slope_frame)

    def height_m(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, float)
        return T.height_at(self.terrain, self.heights, p[..., 0], p[..., 1])

    def normal_at(self, p: np.ndarray) -> np.ndarray:
        p = np.nan_to_num(np.asarray(p, float))  # absent bodies (NaN) read the origin
        return T.normal_at(self.terrain, self.heights, p[..., 0], p[..., 1], radius_m=NORMAL_RADIUS_M)

    def cos_tilt(self, zaxis: np.ndarray, p: np.ndarray) -> np.ndarray:
        return (zaxis * self.normal_at(p)).sum(axis=-1)

    def height_above(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, float)
        return (p[..., 2] - self.height_m(p)) * self.normal_at(p)[..., 2]

    def uphill(self, heading_rad: float) -> np.ndarray:
        """The climb direction: +x (the heading turns the robot instead)."""
        return np.array([1.0, 0.0, 0.0])

    def start_plane(self, radius_m: float = START_RADIUS_M) -> tuple[np.ndarray, np.ndarray]:
        """(point above the origin, unit normal) of the plane fitted to the terrain within ``radius_m``
        of the origin, raised to its highest point there (a robot placed on it touches nothing)."""
        xs, ys = T.grid_axes(self.terrain)
        x, y = np.meshgrid(xs, ys)
        near = x * x + y * y <= radius_m * radius_m
        z = np.asarray(self.heights)[near]
        a, b, c = np.linalg.lstsq(np.stack([x[near], y[near], np.ones(near.sum())], axis=1), z, rcond=None)[0]
        n = np.array([-a, -b, 1.0]) / math.sqrt(a * a + b * b + 1.0)
        residual = (z - (a * x[near] + b * y[near] + c)) * n[2]
        return np.array([0.0, 0.0, c]) + n * max(float(residual.max()), 0.0), n

    @property
    def incline_rad(self) -> float:
        """The incline left to the gravity rotation (slope frame), else 0."""
        return self.terrain.incline_rad if self.slope_frame else 0.0


def install(spec: mujoco.MjSpec, terrain, seed: int = 0, slope_frame: bool = False) -> None:
    """Put ``terrain`` into ``spec`` (the floor plane becomes its heightfield) and record it; ``plane``
    changes nothing."""
    if not terrain.hfield:
        return
    T.add_to_spec(spec, terrain, seed, slope_frame)
    spec.add_text(name=TEXT_NAME, data=json.dumps({"terrain": terrain.as_dict(), "seed": int(seed),
                                                   "slope_frame": bool(slope_frame)}, sort_keys=True))


def recorded(model: mujoco.MjModel) -> tuple | None:
    """(terrain, seed, slope_frame) recorded by :func:`install` in a compiled model, or None (plane)."""
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXT, TEXT_NAME)
    if i < 0:
        return None
    adr, size = int(model.text_adr[i]), int(model.text_size[i])
    rec = json.loads(bytes(model.text_data[adr:adr + size]).split(b"\0", 1)[0].decode())
    d = dict(rec["terrain"])
    return T.make_terrain(d.pop("name"), d), rec["seed"], rec["slope_frame"]


def model_ground(model: mujoco.MjModel, floor_geom: int) -> PlaneGround | FieldGround:
    """The ground of a compiled model: its recorded terrain, else the floor plane ``floor_geom``."""
    rec = recorded(model)
    if rec is not None:
        return FieldGround(*rec)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    return PlaneGround(data.geom_xpos[floor_geom].copy(), data.geom_xmat[floor_geom].reshape(3, 3)[:, 2].copy())

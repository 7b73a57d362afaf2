"""Postures held by the position actuators: `stand` and `crawl` from the build, plus `crouch`.

`stand` and `crawl` are read from a build's ``design.json`` (written from
``kneedesign.describe.poses``). `crouch` is a low walking stance on the feet only (knees clear of the
ground): legged_gym's stance with the hip and knee flexion doubled. Its resting base height is
found in MuJoCo: the base is lowered until the lowest collision geom touches the floor.
"""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np

from kneedesign.errors import InputFileError, ParameterError
from kneedesign.names import LEGS, POSTURES
from kneedesign.sim.engine import Posture

CROUCH_HFE_RAD = 0.8
"""|HFE| of the crouch (front +, hind -); legged_gym's stand uses 0.4."""
CROUCH_KFE_RAD = 1.6
"""|KFE| of the crouch (front -, hind +); legged_gym's stand uses 0.8."""


def crouch_q() -> dict[str, float]:
    q = {}
    for leg in LEGS:
        s = 1.0 if leg[1] == "F" else -1.0
        q.update({f"{leg}_HAA": 0.0, f"{leg}_HFE": s * CROUCH_HFE_RAD, f"{leg}_KFE": -s * CROUCH_KFE_RAD})
    return q


def lowest_geoms(model: mujoco.MjModel, q: dict[str, float]) -> dict[str, float]:
    """Distance [m] from the floor to each robot collision geom, base level at the model's qpos0 height.

    Collision geoms are those that can collide (contype or conaffinity nonzero) on moving bodies.
    """
    data = mujoco.MjData(model)
    for name, value in q.items():
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise ParameterError(f"posture joint {name!r} not in the model")
        data.qpos[model.jnt_qposadr[jid]] = value
    mujoco.mj_forward(model, data)
    floor = [g for g in range(model.ngeom)
             if model.geom_bodyid[g] == 0 and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE]
    if not floor:
        raise InputFileError("model has no floor plane (use the build's mjcf/scene.xml)")
    out = {}
    fromto = np.zeros(6)
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0 or not (model.geom_contype[g] or model.geom_conaffinity[g]):
            continue
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
        out[name] = float(mujoco.mj_geomDistance(model, data, floor[0], g, 10.0, fromto))
    return out


def resting_posture(model: mujoco.MjModel, name: str, q: dict[str, float]) -> Posture:
    """Posture whose base height puts the lowest collision geom on the floor (level base)."""
    free = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
    if len(free) != 1:
        raise InputFileError("model needs exactly one free joint")
    z0 = float(model.qpos0[model.jnt_qposadr[free[0]] + 2])
    dist = lowest_geoms(model, q)
    return Posture.from_dict(name, q, z0 - min(dist.values()))


def load_postures(build_dir: Path, model: mujoco.MjModel) -> dict[str, Posture]:
    """The three postures of a build: stand and crawl from design.json, crouch computed here."""
    path = Path(build_dir) / "design.json"
    try:
        poses = json.loads(path.read_text())["poses"]
    except FileNotFoundError as exc:
        raise InputFileError(f"{path}: not found (run `kneedesign build` first)") from exc
    except (KeyError, json.JSONDecodeError) as exc:
        raise InputFileError(f"{path}: no 'poses' table ({exc})") from exc
    out = {}
    for name in ("stand", "crawl"):
        p = poses.get(name)
        if p is not None:  # a design whose crawl check failed has no crawl pose
            out[name] = Posture.from_dict(name, p["q_rad"], p["base_height_m"])
    out["crouch"] = resting_posture(model, "crouch", crouch_q())
    return out

"""Ground contacts of a MuJoCo state: which bodies touch, where, and the total contact force.

World frame of the model (the floor is a world plane; gravity is rotated for slopes). Vectorised
over MuJoCo's contact arrays, no per-contact Python loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

LEGS = ("LF", "RF", "LH", "RH")
CONTACT_FORCE_MIN_FRACTION = 1e-3
"""A contact supports the robot (enters the stability polygon) when its normal force exceeds this
fraction of the robot's weight."""


@dataclass(frozen=True)
class GeomClasses:
    """Per-geom classification of a model (arrays indexed by geom id).

    Attributes:
        floor: (ngeom,) bool, world plane geoms (the ground).
        robot: (ngeom,) bool, geoms on moving bodies.
        foot_leg: (ngeom,) int, leg index 0..3 for geoms of ``<LEG>_FOOT`` bodies, else -1.
        knee_leg: (ngeom,) int, leg index for geoms of ``<LEG>_KNEE_WHEEL`` bodies, else -1.
        base: (ngeom,) bool, geoms of ``base`` and drive housings (geoms named ``*drive*`` on the
            hip/thigh bodies): touching the ground with them is the paper's failure.
    """

    floor: np.ndarray
    robot: np.ndarray
    foot_leg: np.ndarray
    knee_leg: np.ndarray
    base: np.ndarray


def classify_geoms(model: mujoco.MjModel) -> GeomClasses:
    """Classify every geom of ``model`` by the naming convention of the foundation MJCF."""
    ngeom = model.ngeom
    body = model.geom_bodyid
    floor = (body == 0) & (model.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
    robot = body > 0
    foot_leg = np.full(ngeom, -1)
    knee_leg = np.full(ngeom, -1)
    base = np.zeros(ngeom, bool)
    for g in range(ngeom):
        bname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(body[g])) or ""
        gname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        leg = bname[:2]
        if leg in LEGS and bname.endswith("_FOOT"):
            foot_leg[g] = LEGS.index(leg)
        elif leg in LEGS and bname.endswith("_KNEE_WHEEL"):
            knee_leg[g] = LEGS.index(leg)
        elif bname == "base" or ("drive" in gname.lower() and (bname.endswith("_HIP") or bname.endswith("_THIGH"))):
            base[g] = True
    return GeomClasses(floor=floor, robot=robot, foot_leg=foot_leg, knee_leg=knee_leg, base=base)


@dataclass(frozen=True)
class GroundContacts:
    """Robot-ground contacts of one state.

    Attributes:
        points_m: (k, 3) world contact points that carry load (normal force above the threshold).
        force_n: (3,) total contact force the ground applies to the robot, world frame [N].
        foot: (4,) bool, leg's foot touches (LF, RF, LH, RH).
        knee: (4,) bool, leg's knee wheel touches.
        base: bool, base or a drive housing touches.
        other: bool, another robot geom (shank, thigh shell...) touches.
    """

    points_m: np.ndarray
    force_n: np.ndarray
    foot: np.ndarray
    knee: np.ndarray
    base: bool
    other: bool


def contact_forces_world(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """(ncon, 3) force that geom1 applies to geom2 for every contact, world frame [N].

    Same result as ``mujoco.mj_contactForce`` rotated by the contact frame, for pyramidal and
    elliptic cones, computed from ``efc_force`` for all contacts at once.
    """
    ncon = data.ncon
    if ncon == 0:
        return np.zeros((0, 3))
    con = data.contact
    dim = con.dim[:ncon]
    adr = con.efc_address[:ncon]
    f_local = np.zeros((ncon, 3))
    active = adr >= 0
    efc = data.efc_force
    if model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC:
        for k in range(3):
            sel = active & (dim > k)
            f_local[sel, k] = efc[adr[sel] + k]
    else:
        # Pyramidal: 2(dim-1) edge forces; normal = their sum, tangent j = mu_j (f_2j - f_2j+1).
        sel1 = active & (dim == 1)
        f_local[sel1, 0] = efc[adr[sel1]]
        for d in np.unique(dim[active & (dim > 1)]):
            sel = active & (dim == d)
            edges = efc[adr[sel, None] + np.arange(2 * (d - 1))[None, :]]
            f_local[sel, 0] = edges.sum(axis=1)
            for j in range(min(d - 1, 2)):
                f_local[sel, 1 + j] = (edges[:, 2 * j] - edges[:, 2 * j + 1]) * con.friction[:ncon][sel, j]
    frame = con.frame[:ncon].reshape(ncon, 3, 3)  # rows: normal, tangent1, tangent2 (world)
    return np.einsum("nij,ni->nj", frame, f_local)


def ground_contacts(model: mujoco.MjModel, data: mujoco.MjData, classes: GeomClasses, weight_n: float) -> GroundContacts:
    """Robot-ground contacts of the state in ``data`` (after mj_forward)."""
    ncon = data.ncon
    g1 = data.contact.geom1[:ncon]
    g2 = data.contact.geom2[:ncon]
    f12 = contact_forces_world(model, data)
    floor1 = classes.floor[g1] & classes.robot[g2]
    floor2 = classes.floor[g2] & classes.robot[g1]
    ground = floor1 | floor2
    robot_geom = np.where(floor1, g2, g1)[ground]
    # Force on the robot: +f when the robot is geom2, -f when it is geom1.
    f_robot = np.where(floor1[ground, None], f12[ground], -f12[ground])
    normal_world = data.contact.frame[:ncon, :3][ground]
    f_normal = np.abs(np.einsum("nk,nk->n", f_robot, normal_world))
    loaded = f_normal > CONTACT_FORCE_MIN_FRACTION * weight_n
    points = data.contact.pos[:ncon][ground][loaded].copy()
    foot = np.zeros(4, bool)
    knee = np.zeros(4, bool)
    fl = classes.foot_leg[robot_geom]
    kl = classes.knee_leg[robot_geom]
    foot[fl[fl >= 0]] = True
    knee[kl[kl >= 0]] = True
    base = bool(classes.base[robot_geom].any())
    other = bool(np.any((fl < 0) & (kl < 0) & ~classes.base[robot_geom]))
    return GroundContacts(points_m=points, force_n=f_robot.sum(axis=0), foot=foot, knee=knee, base=base, other=other)

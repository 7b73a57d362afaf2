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
    """Robot-ground contacts of K states (arrays over the K samples).

    Attributes:
        points_m: (K, N, 3) world contact points that carry load (normal force above
            CONTACT_FORCE_MIN_FRACTION of the weight), NaN-padded (the stability module's convention).
        force_n: (K, 3) total contact force the ground applies to the robot, world frame [N].
        foot: (K, 4) bool, the leg's foot touches (LF, RF, LH, RH).
        knee: (K, 4) bool, the leg's knee wheel touches.
        base: (K,) bool, base or a drive housing touches.
        other: (K,) bool, another robot geom (shank, thigh shell...) touches.
    """

    points_m: np.ndarray
    force_n: np.ndarray
    foot: np.ndarray
    knee: np.ndarray
    base: np.ndarray
    other: np.ndarray


@dataclass(frozen=True)
class ContactArrays:
    """MuJoCo's contact arrays of one or more states (concatenated), copied out of MjData.

    ``sample`` gives the state index of each contact; ``efc_address`` indexes the concatenated
    ``efc_force``. Fetch with :meth:`of` right after ``mj_forward`` (each MjData attribute access
    costs ~10 us, so the arrays are taken once per state).
    """

    sample: np.ndarray  # (n,)
    geom: np.ndarray  # (n, 2)
    dim: np.ndarray
    efc_address: np.ndarray
    frame: np.ndarray  # (n, 9) rows normal, tangent1, tangent2
    pos: np.ndarray  # (n, 3)
    friction: np.ndarray  # (n, 5)
    efc_force: np.ndarray

    @classmethod
    def of(cls, data: mujoco.MjData, sample: int = 0) -> "ContactArrays":
        con = data.contact
        dim = np.array(con.dim)
        return cls(sample=np.full(len(dim), sample), geom=np.array(con.geom), dim=dim,
                   efc_address=np.array(con.efc_address), frame=np.array(con.frame), pos=np.array(con.pos),
                   friction=np.array(con.friction), efc_force=np.array(data.efc_force))

    @classmethod
    def concatenate(cls, parts: "list[ContactArrays]") -> "ContactArrays":
        offsets = np.cumsum([0] + [len(p.efc_force) for p in parts[:-1]])
        return cls(
            sample=np.concatenate([p.sample for p in parts]),
            geom=np.concatenate([p.geom.reshape(-1, 2) for p in parts]).astype(int),
            dim=np.concatenate([p.dim for p in parts]).astype(int),
            efc_address=np.concatenate([np.where(p.efc_address >= 0, p.efc_address + o, -1)
                                        for p, o in zip(parts, offsets)]).astype(int),
            frame=np.concatenate([p.frame.reshape(-1, 9) for p in parts]),
            pos=np.concatenate([p.pos.reshape(-1, 3) for p in parts]),
            friction=np.concatenate([p.friction.reshape(-1, 5) for p in parts]),
            efc_force=np.concatenate([p.efc_force for p in parts]))


def _forces_world(c: ContactArrays, elliptic: bool) -> np.ndarray:
    ncon = len(c.dim)
    if ncon == 0:
        return np.zeros((0, 3))
    dim, adr, efc = c.dim, c.efc_address, c.efc_force
    active = adr >= 0
    # Elliptic: efc rows are (normal, tangent1, tangent2, ...). Pyramidal: 2(dim-1) edge forces with
    # normal = their sum and tangent j = mu_j (f_2j - f_2j+1); dim 1 has the normal row only.
    width = 3 if elliptic else max(1, 2 * (int(dim.max()) - 1))
    rows = np.arange(width)[None, :]
    n_rows = np.minimum(dim, 3) if elliptic else np.maximum(1, 2 * (dim - 1))
    valid = active[:, None] & (rows < n_rows[:, None])
    vals = np.where(valid, efc[np.where(valid, adr[:, None] + rows, 0)], 0.0)
    if elliptic:
        f_local = vals
    else:
        f_local = np.zeros((ncon, 3))
        f_local[:, 0] = vals.sum(axis=1)
        for j in range(min(2, width // 2)):
            has = dim > j + 1
            f_local[:, 1 + j] = np.where(has, (vals[:, 2 * j] - vals[:, 2 * j + 1]) * c.friction[:, j], 0.0)
    return np.einsum("nij,ni->nj", c.frame.reshape(ncon, 3, 3), f_local)


def contact_forces_world(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """(ncon, 3) force that geom1 applies to geom2 for every contact, world frame [N].

    Same result as ``mujoco.mj_contactForce`` rotated by the contact frame, for pyramidal and
    elliptic cones, computed from ``efc_force`` for all contacts at once.
    """
    return _forces_world(ContactArrays.of(data), model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC)


def ground_contacts(c: ContactArrays, n_samples: int, classes: GeomClasses, weight_n: float,
                    elliptic: bool) -> GroundContacts:
    """Robot-ground contacts of ``n_samples`` states from their concatenated contact arrays.

    Args:
        c: contacts of the states (see :class:`ContactArrays`).
        n_samples: K, the number of states.
        classes: geom classification of the model.
        weight_n: robot weight [N], for the load threshold.
        elliptic: the model's friction cone is elliptic.
    """
    g1, g2 = c.geom[:, 0], c.geom[:, 1]
    f12 = _forces_world(c, elliptic)
    floor1 = classes.floor[g1] & classes.robot[g2]
    floor2 = classes.floor[g2] & classes.robot[g1]
    ground = floor1 | floor2
    robot_geom = np.where(floor1, g2, g1)[ground]
    sample = c.sample[ground]
    # Force on the robot: +f when the robot is geom2, -f when it is geom1.
    f_robot = np.where(floor1[ground, None], f12[ground], -f12[ground])
    force = np.zeros((n_samples, 3))
    np.add.at(force, sample, f_robot)
    f_normal = np.abs(np.einsum("nk,nk->n", f_robot, c.frame[ground, :3]))
    loaded = f_normal > CONTACT_FORCE_MIN_FRACTION * weight_n
    # NaN-padded points: rank each loaded contact within its sample.
    ls, lp = sample[loaded], c.pos[ground][loaded]
    counts = np.bincount(ls, minlength=n_samples)
    order = np.argsort(ls, kind="stable")
    ls, lp = ls[order], lp[order]
    rank = np.arange(len(ls)) - np.concatenate([[0], np.cumsum(counts)[:-1]])[ls]
    points = np.full((n_samples, max(int(counts.max(initial=0)), 1), 3), np.nan)
    points[ls, rank] = lp
    foot = np.zeros((n_samples, 4), bool)
    knee = np.zeros((n_samples, 4), bool)
    fl = classes.foot_leg[robot_geom]
    kl = classes.knee_leg[robot_geom]
    foot[sample[fl >= 0], fl[fl >= 0]] = True
    knee[sample[kl >= 0], kl[kl >= 0]] = True
    is_base = classes.base[robot_geom]
    base = np.zeros(n_samples, bool)
    base[sample[is_base]] = True
    other = np.zeros(n_samples, bool)
    other[sample[(fl < 0) & (kl < 0) & ~is_base]] = True
    return GroundContacts(points_m=points, force_n=force, foot=foot, knee=knee, base=base, other=other)

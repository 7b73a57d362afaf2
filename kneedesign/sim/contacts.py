"""Ground contacts of MuJoCo states: which bodies touch, where, and the total contact force.

World frame of the model (the floor is a world plane; gravity is rotated for slopes).

Two ways in. :func:`add_contact_sensors` puts MuJoCo contact sensors into a spec, so that
``mujoco.rollout`` records the robot-floor contacts of every step as sensor data while it steps
(no second ``mj_forward`` per sample); :func:`ground_contacts_from_sensors` reads K recorded rows
at once. :func:`contact_forces_world` gives the world force of every contact of one MjData,
vectorised over MuJoCo's contact arrays (no per-contact Python loop).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from kneedesign.names import LEGS
FLOOR_TYPES = (int(mujoco.mjtGeom.mjGEOM_PLANE), int(mujoco.mjtGeom.mjGEOM_HFIELD))
"""Geom types of the ground: the floor plane, or the heightfield that replaces it (kneedesign.sim.terrain)."""
CONTACT_FORCE_MIN_FRACTION = 1e-3
"""A contact supports the robot (enters the stability polygon) when its normal force exceeds this
fraction of the robot's weight."""


@dataclass(frozen=True)
class GeomClasses:
    """Per-geom classification of a model (arrays indexed by geom id).

    Attributes:
        floor: (ngeom,) bool, world plane or heightfield geoms (the ground).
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
    floor = (body == 0) & np.isin(model.geom_type, FLOOR_TYPES)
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
    """MuJoCo's contact arrays of one state, copied out of MjData right after ``mj_forward``.

    ``efc_address`` indexes ``efc_force``.
    """

    geom: np.ndarray  # (n, 2)
    dim: np.ndarray
    efc_address: np.ndarray
    frame: np.ndarray  # (n, 9) rows normal, tangent1, tangent2
    pos: np.ndarray  # (n, 3)
    friction: np.ndarray  # (n, 5)
    efc_force: np.ndarray

    @classmethod
    def of(cls, data: mujoco.MjData) -> "ContactArrays":
        con = data.contact
        return cls(geom=np.array(con.geom), dim=np.array(con.dim),
                   efc_address=np.array(con.efc_address), frame=np.array(con.frame), pos=np.array(con.pos),
                   friction=np.array(con.friction), efc_force=np.array(data.efc_force))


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


# ------------------------------------------------------------------------------ contact sensors
SENSOR_PREFIX = "kneedesign_"
"""Name prefix of the sensors :func:`add_contact_sensors` adds."""
MAX_SENSED_CONTACTS = 32
"""Robot-floor contacts recorded per step, the most loaded first. Crawling on the paper design has up
to 36 contacts of which at most 23 carry load (above CONTACT_FORCE_MIN_FRACTION), so the slots past
the 23rd hold only unloaded ones; a robot lying on its base (a failure anyway, 145 contacts) keeps
its 32 most loaded contacts in the support polygon."""
MAX_SENSED_TERRAIN_CONTACTS = 64
"""...on heightfield terrains, where a flat face makes contacts cell by cell on every tile it spans."""
_FOUND, _FORCE, _POS = 1, 2, 16  # mjtConDataField bits of a contact sensor's ``data``
_REDUCE_MAXFORCE, _REDUCE_NETFORCE = 2, 3
_SLOT = 7  # found, force (3, contact frame: normal first), pos (3)


@dataclass(frozen=True)
class SensorLayout:
    """Where the sensors of :func:`add_contact_sensors` sit in a compiled model's ``sensordata``.

    Attributes:
        contacts_adr: first value of the robot-floor contact slots (``n_slots`` x (found, force in the
            contact frame, world position)), sorted by normal force.
        n_slots: number of slots.
        net_force_adr: net force the robot applies to the floor, world frame [N] (3 values).
        com_adr, com_vel_adr: CoM [m] and CoM velocity [m/s] of the robot (the free body's subtree).
        base_adr: "found" values of the base body and of each drive housing geom.
        foot_adr, knee_adr: (4,) "found" value of each leg's foot / knee wheel body, -1 when absent.
            In traced models the net force the body applies to the floor (world, 3) and the
            force-weighted contact centroid (world, 3) follow it.
        foot_frame_adr, knee_frame_adr: (4, 3) addresses of the body frame's position, linear and
            angular velocity (world coordinates, 3 values each), -1 when absent.
        traced: the model has the per-foot and per-knee sensors (``add_contact_sensors(trace=True)``).
    """

    contacts_adr: int
    n_slots: int
    net_force_adr: int
    com_adr: int
    com_vel_adr: int
    base_adr: np.ndarray
    foot_adr: np.ndarray
    knee_adr: np.ndarray
    traced: bool
    foot_frame_adr: np.ndarray = field(default_factory=lambda: np.full((4, 3), -1))
    knee_frame_adr: np.ndarray = field(default_factory=lambda: np.full((4, 3), -1))


def add_contact_sensors(spec: mujoco.MjSpec, n_slots: int = MAX_SENSED_CONTACTS, trace: bool = True) -> None:
    """Add the engine's robot-floor contact, CoM and failure-detection sensors to ``spec`` (in place).

    The robot is the subtree of the one free-jointed body; the floor is the first world plane (or
    heightfield) geom (named ``kneedesign_floor`` if it has no name). ``trace`` adds a "touching" sensor per foot and
    knee wheel (for traces and contact maps; each contact sensor costs ~0.3 % of a step) and the
    marker ``kneedesign_trace``. Sensors are passive: they do not change the physics. A spec that
    already has them is left as it is.
    """
    if any(s.name == SENSOR_PREFIX + "contacts" for s in spec.sensors):
        return
    model = spec.compile()
    classes = classify_geoms(model)
    floors = np.flatnonzero(classes.floor)
    free = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
    if len(floors) == 0 or len(free) != 1:
        return  # the engine reports these with its own message
    floor = [g for g in spec.worldbody.geoms if int(g.type) in FLOOR_TYPES][0]  # = floors[0]
    if not floor.name:
        floor.name = SENSOR_PREFIX + "floor"
    robot = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.jnt_bodyid[free[0]]))
    sens, obj, con = mujoco.mjtSensor, mujoco.mjtObj, mujoco.mjtSensor.mjSENS_CONTACT

    # A tiled terrain (several ground geoms, kneedesign.sim.terrain) is matched as the world body's geoms.
    ref = (obj.mjOBJ_GEOM, floor.name) if len(floors) == 1 else (obj.mjOBJ_BODY, "world")

    def contact(name, objtype, objname, data, reduce=_REDUCE_MAXFORCE, num=1):
        spec.add_sensor(name=SENSOR_PREFIX + name, type=con, objtype=objtype, objname=objname,
                        reftype=ref[0], refname=ref[1], intprm=[data, reduce, num])

    contact("contacts", obj.mjOBJ_XBODY, robot, _FOUND | _FORCE | _POS, num=n_slots)
    contact("net_force", obj.mjOBJ_XBODY, robot, _FORCE, reduce=_REDUCE_NETFORCE)
    spec.add_sensor(name=SENSOR_PREFIX + "com", type=sens.mjSENS_SUBTREECOM, objtype=obj.mjOBJ_BODY, objname=robot)
    spec.add_sensor(name=SENSOR_PREFIX + "com_vel", type=sens.mjSENS_SUBTREELINVEL, objtype=obj.mjOBJ_BODY,
                    objname=robot)
    collides = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    body_name = {b: mujoco.mj_id2name(model, obj.mjOBJ_BODY, b) for b in range(model.nbody)}
    # failure contacts: one sensor for the base body, one per drive-housing geom on the legs
    base_geoms = np.flatnonzero(classes.base & collides)
    on_base = np.array([body_name[int(model.geom_bodyid[g])] == "base" for g in base_geoms], bool)
    if on_base.any():
        contact("base_body", obj.mjOBJ_BODY, "base", _FOUND)
    for g in base_geoms[~on_base]:
        gname = mujoco.mj_id2name(model, obj.mjOBJ_GEOM, int(g))
        contact(f"base_geom_{gname}", obj.mjOBJ_GEOM, gname, _FOUND)
    if not trace:
        return
    spec.add_sensor(name=SENSOR_PREFIX + "trace", type=sens.mjSENS_CLOCK)
    for kind, legs in (("foot", classes.foot_leg), ("knee", classes.knee_leg)):
        for leg in range(len(LEGS)):
            geoms = np.flatnonzero((legs == leg) & collides)
            if len(geoms):  # the classification names one body per leg and kind
                body = body_name[int(model.geom_bodyid[geoms[0]])]
                # found, net force (world) and force-weighted contact centroid (world)
                contact(f"{kind}_{LEGS[leg]}", obj.mjOBJ_BODY, body, _FOUND | _FORCE | _POS, reduce=_REDUCE_NETFORCE)
                for what, stype in (("pos", sens.mjSENS_FRAMEPOS), ("linvel", sens.mjSENS_FRAMELINVEL),
                                    ("angvel", sens.mjSENS_FRAMEANGVEL)):  # body frame, world coordinates
                    spec.add_sensor(name=f"{SENSOR_PREFIX}{kind}_{LEGS[leg]}_{what}", type=stype,
                                    objtype=obj.mjOBJ_XBODY, objname=body)


def sensor_layout(model: mujoco.MjModel) -> SensorLayout | None:
    """The :class:`SensorLayout` of a model compiled from a spec with :func:`add_contact_sensors`, or None."""
    names = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SENSOR, i): i for i in range(model.nsensor)}
    if SENSOR_PREFIX + "contacts" not in names:
        return None

    def adr(name: str) -> int:
        i = names.get(SENSOR_PREFIX + name)
        return -1 if i is None else int(model.sensor_adr[i])

    contacts = names[SENSOR_PREFIX + "contacts"]
    base = [int(model.sensor_adr[i]) for n, i in names.items() if n and n.startswith(SENSOR_PREFIX + "base_")]
    return SensorLayout(
        contacts_adr=int(model.sensor_adr[contacts]), n_slots=int(model.sensor_dim[contacts]) // _SLOT,
        net_force_adr=adr("net_force"), com_adr=adr("com"), com_vel_adr=adr("com_vel"),
        base_adr=np.array(base, int), foot_adr=np.array([adr(f"foot_{leg}") for leg in LEGS]),
        knee_adr=np.array([adr(f"knee_{leg}") for leg in LEGS]), traced=SENSOR_PREFIX + "trace" in names,
        foot_frame_adr=np.array([[adr(f"foot_{leg}_{w}") for w in ("pos", "linvel", "angvel")] for leg in LEGS]),
        knee_frame_adr=np.array([[adr(f"knee_{leg}_{w}") for w in ("pos", "linvel", "angvel")] for leg in LEGS]))


def ground_contacts_from_sensors(sensordata: np.ndarray, layout: SensorLayout, weight_n: float) -> GroundContacts:
    """Robot-ground contacts of K states from their sensor rows ((K, nsensordata), vectorised).

    A sensor row computed by ``mj_forward`` at a state describes that state; in a rollout, row j
    belongs to the state before step j (the recorded state j - 1).
    """
    sd = np.asarray(sensordata, float)
    k_count = len(sd)
    slots = sd[:, layout.contacts_adr:layout.contacts_adr + _SLOT * layout.n_slots].reshape(k_count, -1, _SLOT)
    found = slots[:, 0, 0]
    filled = np.arange(layout.n_slots)[None, :] < found[:, None]
    loaded = filled & (slots[:, :, 1] > CONTACT_FORCE_MIN_FRACTION * weight_n)
    width = max(int(loaded.sum(axis=1).max(initial=0)), 1)  # sorted by force: loaded slots come first
    points = np.where(loaded[:, :width, None], slots[:, :width, 4:7], np.nan)
    force = -sd[:, layout.net_force_adr:layout.net_force_adr + 3]  # the floor's force on the robot

    def touching(adr: np.ndarray) -> np.ndarray:  # (K, len(adr)) contact counts, 0 for absent sensors
        return np.where(adr >= 0, sd[:, np.maximum(adr, 0)], 0.0).reshape(k_count, len(adr))

    foot, knee, base = touching(layout.foot_adr), touching(layout.knee_adr), touching(layout.base_adr)
    named = foot.sum(axis=1) + knee.sum(axis=1) + base.sum(axis=1)
    return GroundContacts(points_m=points, force_n=force, foot=foot > 0, knee=knee > 0, base=(base > 0).any(axis=1),
                          other=found > named)


@dataclass(frozen=True)
class LimbContacts:
    """Per-foot and per-knee-wheel contact data of K states, from a traced model's sensor rows.

    Arrays are (K, 4, 3) over the legs (LF, RF, LH, RH), world frame; NaN where the model has no
    such body. ``*_force_n`` is the ground's net force on the body [N] (zero when it does not touch);
    ``*_centroid_m`` the force-weighted contact centroid [m] (meaningless when not touching);
    ``*_pos_m``, ``*_vel_m_s``, ``*_angvel_rad_s`` the body frame's position and velocities.
    """

    foot_force_n: np.ndarray
    knee_force_n: np.ndarray
    foot_centroid_m: np.ndarray
    knee_centroid_m: np.ndarray
    foot_pos_m: np.ndarray
    knee_pos_m: np.ndarray
    foot_vel_m_s: np.ndarray
    knee_vel_m_s: np.ndarray
    foot_angvel_rad_s: np.ndarray
    knee_angvel_rad_s: np.ndarray

    def contact_point_velocity(self, kind: str) -> np.ndarray:
        """(K, 4, 3) velocity of the body's material point at its contact centroid [m/s] (world)."""
        pos, vel, w, c = (getattr(self, f"{kind}_{x}") for x in ("pos_m", "vel_m_s", "angvel_rad_s", "centroid_m"))
        return vel + np.cross(w, c - pos)


def limb_contacts_from_sensors(sensordata: np.ndarray, layout: SensorLayout) -> LimbContacts:
    """:class:`LimbContacts` of K sensor rows ((K, nsensordata); needs a traced layout)."""
    sd = np.asarray(sensordata, float)
    k_count = len(sd)

    def block(adr: np.ndarray, offset: int) -> np.ndarray:  # (K, 4, 3) values adr+offset .. +2, NaN if absent
        out = np.full((k_count, len(adr), 3), np.nan)
        for leg, a in enumerate(adr):
            if a >= 0:
                out[:, leg] = sd[:, a + offset:a + offset + 3]
        return out

    out = {}
    for kind in ("foot", "knee"):
        found = getattr(layout, f"{kind}_adr")
        frame = getattr(layout, f"{kind}_frame_adr")
        out[f"{kind}_force_n"] = -block(found, 1)  # the sensor gives the body's force on the floor
        out[f"{kind}_centroid_m"] = block(found, 4)
        out[f"{kind}_pos_m"] = block(frame[:, 0], 0)
        out[f"{kind}_vel_m_s"] = block(frame[:, 1], 0)
        out[f"{kind}_angvel_rad_s"] = block(frame[:, 2], 0)
    return LimbContacts(**out)

"""Crawl: the knee gait. The knee wheels roll, driven by the KFE; the feet touch at the ends of the stances.

The design shapes the gait. The wheel is centred on the KFE axis and fixed to the shank, so a wheel on the
ground rolls only when the shank turns, and the shank turns only by the KFE. The stance therefore keeps each
wheel centre fixed in the base frame (HAA and HFE hold it, by the closed-form 2-DoF IK of a point on the KFE
axis) at ``r`` above the ground, and drives the shank angle ``s = q_hfe + q_kfe`` (the shank's turn about the
base's y axis) at ``v_hip / r``: the wheel rolls, and the base moves with its centres. At a base height ``h``
the wheel centre lies ``h - r`` below the hip, so its fore-aft place is fixed (front knees ahead of their
hips, hind knees behind, the thigh of length ``L`` at ``asin((h - r) / L)``); only the lateral place moves
(``vy`` and yaw are swept sideways, as feet would be).

The feet. With the wheel on the ground a foot touches only at one shank angle per side (the foot sphere
meets the ground when the shank points ~12 deg below the horizontal); rolling forward lifts a foot that
trails its knee and lowers one that leads it. So each stance window ends at that angle: the front feet trail
their knees and are planted at touchdown (knee and foot, then knee), the hind feet lead theirs and are planted
at lift-off (knee, then knee and foot): the crawl keyframe's shank directions, so the start needs no flip.
In swing (diagonal pairs, like a trot, duty ``duty``) the wheel lifts by ``step_height_m`` and the shank turns
back by the stance's roll ``v T_stance / r`` on a cubic from rest to the rolling rate, so the wheel lands
rolling at the ground speed (no skid).

Targets are written for the desired level attitude (never rotated by the measured roll and pitch), joint
targets from closed-form IK, the stance weight fed forward through the transposed Jacobian of the wheel's
contact point (which also gives the rolling torque a slope needs). Vectorised over the batch.

Limits (:func:`crawl_limits`): a design that cannot crawl says which limit binds instead of failing silently:
``knee_wheel`` (no wheel), ``wheel_offset`` (a wheel centre off the KFE axis), ``reach`` (the hip is more than a thigh above the wheel centre), ``clearance``
(a base, drive or shin geom nearer the ground than ``min_clearance_m`` in the stance pose), ``hfe_torque``
(the weight on the cycle's mean number of stance legs, on the thigh's lever, above the actuator limit; with two
legs down the paper design reaches 73 N m of 80, and 80 with 5 kg more) and, for speed only, ``kfe_speed`` (the
swing's shank rate): commands are clipped to the fastest speed it allows.

Sideways and turning. A wheel cannot roll sideways, so ``vy`` and the yaw rate's sideways part (``yaw x`` at
each hip) come from the stances sweeping each wheel sideways in the base frame (it stays put on the ground as the
hip passes it) and the swings carrying it back. With its height kept, a wheel centre stays at least ``arm`` (HAA
-> HFE -> KFE -> wheel, lateral: 0.244 m on the paper design) from the HAA axis, so at the crawl's height (the
centre 3 cm below that axis) it reaches only 2 mm inwards of its nominal place, and outwards the HAA rolls the leg
until the KFE drive nears the ground (14 mm). Two things widen that reach:

- the ground point, not the centre, stays put: a leg rolled by the HAA by ``q`` leans its wheel on the rim
  ``r sin q`` outwards of the centre, and turning the HAA rolls the wheel over its rim, so the targets place the
  ground point (:func:`ground_lateral_m`; sweeping the centres overshot a 0.1 m/s command by half);
- a steering height: the controller raises the base, up to ``steer_height_m``, to the lowest height whose reach
  spans the stance's commanded sweep (:func:`steer_height_m`); a centre further below the HAA axis reaches
  further in (``sqrt(arm^2 - dz^2)``). Zero ``vy`` and yaw commands keep ``base_height_m`` (the heading hold's
  corrections do not raise it). Higher, the thigh is steeper: its HFE lever, hence the torque, is smaller.

A sideways centre also moves fore-aft (two DoF): the stance rolls the wheel by that shift too. :func:`crawl_limits`
tabulates the usable reach (``LATERAL_REACH_SHARE`` of the clearance- or IK-limited one, as ground points) over
the heights (``steer_table_m``; ``steer_limit`` names what ends it: ``steer_height_m``, or ``reach`` / ``clearance``
below it) and bounds the commands by the top height's (``max_lateral_m_s``, ``max_yaw_rate_rad_s``: the
sweep over a stance, at the farthest hip). A command is scaled as a whole, its direction kept (a turn keeps its
radius), to the largest share that keeps its speed, its fastest wheel's rolling speed (``|vx| + |yaw| y``: the
swing's KFE rate), its farthest hip's sideways speed and its yaw rate within these limits.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import mujoco
import numpy as np

from kneedesign.describe.model import LEGS
from kneedesign.errors import ParameterError
from kneedesign.gaits.kinematics import LegChain, fast_clip, inverse, jacobian, shank_point_m
from kneedesign.gaits.params import CrawlParams, load_gait
from kneedesign.gaits.trot import first_order, heading_yaw_rate, yaw_of
from kneedesign.sim.contacts import classify_geoms
from kneedesign.tolerances import DIVIDE_GUARD, ZERO_NORM

#: Phase offsets of LF, RF, LH, RH before the hind lag: diagonal pairs (LF+RH, RF+LH) half a period apart.
CRAWL_PHASE = np.array([0.0, 0.5, 0.5, 0.0])
FRONT = np.array([True, True, False, False])
#: Share of the wheel centres' clearance- or IK-limited reach, outwards and inwards (:func:`_max_outward_m`), a
#: stance's lateral sweep may use. The reach is the level stance pose's; the robot sags below it, and sweeping the
#: whole outward reach at 0.13 m (paper design: 14 mm, 0.027 m/s) touched the base after 1.2 s under a 0.2 m/s +
#: 0.5 rad/s command (half: no contact). Kept for the steering heights: no base contact in any turning run.
LATERAL_REACH_SHARE = 0.5
#: Highest steering height, as the share of a thigh the hip may be above the wheel centre: near a vertical thigh
#: the knee's fore-aft place runs away with the height (d x / d h = -dz / dx).
STEER_REACH_SHARE = 0.95


class CrawlLimitError(ParameterError):
    """The design cannot crawl: the message names the binding limit, its value and its bound."""


@dataclass(frozen=True)
class CrawlGeometry:
    """What the crawl needs of one design (legs in LEGS order)."""

    chain: LegChain
    wheel_m: np.ndarray          # (4, 3) wheel centre in the shank frames (on the KFE axis)
    foot_m: np.ndarray           # (4, 3) foot sphere centre in the shank frames
    wheel_radius_m: float
    foot_radius_m: float
    thigh_m: np.ndarray          # (4,) HFE -> KFE length in the sagittal plane

    # cached: the controller reads both every control period (the geometry is frozen; do not write the arrays)
    @cached_property
    def lateral_m(self) -> np.ndarray:
        """(4,) wheel-centre y in the base frame at HAA = 0."""
        c = self.chain
        return c.haa_origin_m[:, 1] + c.hfe_offset_m[:, 1] + c.kfe_offset_m[:, 1] + self.wheel_m[:, 1]

    @cached_property
    def side(self) -> np.ndarray:
        """(4,) +1 for the left legs, -1 for the right (the sign of outwards in base y)."""
        return np.sign(self.lateral_m)

    @cached_property
    def haa_arm_m(self) -> np.ndarray:
        """(4,) the wheel centre's lateral offset from the HAA axis (signed, HAA -> HFE -> KFE -> wheel)."""
        c = self.chain
        return c.hfe_offset_m[:, 1] + c.kfe_offset_m[:, 1] + self.wheel_m[:, 1]

    @cached_property
    def hip_xz_m(self) -> np.ndarray:
        """(4, 2) HFE origin x, z in the base frame at HAA = 0."""
        c = self.chain
        return (c.haa_origin_m + c.hfe_offset_m)[:, [0, 2]]


def _shank_geom_point_m(model: mujoco.MjModel, geom_suffix: str) -> np.ndarray:
    """(4, 3) centre of the geoms ``<LEG>_<geom_suffix>`` in KFE-aligned shank axes (as shank_point_m)."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    out = np.empty((4, 3))
    pitch = np.empty(9)
    for k, leg in enumerate(LEGS):
        shank = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_SHANK")
        g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_{geom_suffix}")
        if shank < 0 or g < 0:
            raise CrawlLimitError("crawl: this design cannot crawl: knee_wheel binds: "   # the limit, not the part
                                  f"no {leg}_SHANK / "
                                  f"{leg}_{geom_suffix} in the model")
        mujoco.mju_quat2Mat(pitch, model.body_quat[shank])
        out[k] = pitch.reshape(3, 3) @ data.xmat[shank].reshape(3, 3).T @ (data.geom_xpos[g] - data.xpos[shank])
    return out


def _wheel_geoms(model: mujoco.MjModel, leg: str) -> np.ndarray:
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_KNEE_WHEEL")
    if body < 0:
        return np.zeros(0, int)
    g = np.flatnonzero((model.geom_bodyid == body) & ((model.geom_contype != 0) | (model.geom_conaffinity != 0)))
    return g


def _lowest_z_m(model: mujoco.MjModel, data: mujoco.MjData, g: int) -> float:
    """World z [m] of the lowest point of geom ``g`` (its support point along -z; a mesh by its vertices, which
    span its convex collision hull). The crawl's design checks measure over the level plane z = 0, not over the
    model's floor: on a heightfield terrain that geom sits at the field's lowest height, not under the robot."""
    z, rot, size = float(data.geom_xpos[g, 2]), data.geom_xmat[g].reshape(3, 3), model.geom_size[g]
    down = np.abs(rot[2])                                           # |z| of the geom's axes in the world
    kind = model.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_MESH:
        adr, n = model.mesh_vertadr[model.geom_dataid[g]], model.mesh_vertnum[model.geom_dataid[g]]
        return z + float((model.mesh_vert[adr:adr + n] @ rot[2]).min())
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return z - size[0]
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        return z - down[2] * size[1] - size[0]
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        return z - down[2] * size[1] - size[0] * np.sqrt(max(1.0 - down[2] ** 2, 0.0))
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return z - float(down @ size)
    if kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        return z - float(np.linalg.norm(rot[2] * size))
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
    raise ParameterError(f"crawl: robot geom {name} has type {mujoco.mjtGeom(kind).name}, which the crawl's "
                         f"ground checks do not measure (mesh, sphere, capsule, cylinder, box, ellipsoid)")


def wheel_radius_m(model: mujoco.MjModel) -> float:
    """The knee wheel's rolling radius [m]: the wheel centre's height above the lowest point of its collision
    geoms (LF leg, the model's qpos0). A property of the design: measured over a level plane, never over the
    model's floor, so a heightfield terrain reads the same radius as the plane."""
    wheels = _wheel_geoms(model, "LF")
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "LF_knee")
    if len(wheels) == 0 or site < 0:
        raise CrawlLimitError("crawl: this design cannot crawl: knee_wheel binds: it has no knee wheel (no "
                              "LF_KNEE_WHEEL body / LF_knee site)")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    height = float(data.site_xpos[site, 2]) - min(_lowest_z_m(model, data, int(g)) for g in wheels)
    # the wheel is round about the KFE axis: its radius is the same at every shank angle
    return height


def crawl_geometry(model: mujoco.MjModel) -> CrawlGeometry:
    r = wheel_radius_m(model)
    chain = LegChain.from_model(model)
    wheel = shank_point_m(model, "knee")
    foot = _shank_geom_point_m(model, "foot")
    g = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "LF_foot")
    foot_r = float(model.geom_size[g, 0])
    thigh = np.hypot(chain.kfe_offset_m[:, 0], chain.kfe_offset_m[:, 2])
    return CrawlGeometry(chain, wheel, foot, r, foot_r, thigh)


# ------------------------------------------------------------------------------------------ kinematics
def foot_contact_angle_rad(geo: CrawlGeometry, press_m: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """(4,) shank angle ``s`` [rad] at which the foot meets the ground with the wheel on it (level base, HAA 0),
    on each leg's side (front feet trailing the knee, hind feet leading it), and (4,) the sign of ``ds`` that
    lifts the foot from there (the side the stance keeps to)."""
    d = geo.foot_m - geo.wheel_m
    dx, dz = d[:, 0], d[:, 2]
    amp = np.hypot(dx, dz)
    z_rel = geo.foot_radius_m - press_m - geo.wheel_radius_m      # foot centre height - wheel centre height
    beta = np.arctan2(dx, dz)
    a = np.arccos(np.clip(z_rel / amp, -1.0, 1.0))
    cands = np.stack([-beta + a, -beta - a], axis=0)                 # z_rel(s) = amp cos(s + beta)
    x_rel = np.cos(cands) * dx + np.sin(cands) * dz
    want_behind = FRONT[None, :]
    pick = np.where(want_behind, x_rel < 0.0, x_rel > 0.0)
    s = np.where(pick[0], cands[0], cands[1])
    lift = -np.sin(s + beta)                                         # d z_rel / ds / amp
    return s, np.sign(lift)


def _haa_rad(geo: CrawlGeometry, vy: np.ndarray, vz) -> tuple[np.ndarray, np.ndarray]:
    """(the centre's lateral place from the HAA axis held at the reachable edge, the HAA angle [rad]) of wheel
    centres ``vy`` sideways of and ``vz`` above the HAA axes (B, 4): the closed form of :func:`wheel_centre_m`."""
    side, arm = geo.side, geo.haa_arm_m
    vy = side * np.maximum(side * vy, np.sqrt(np.maximum(arm * arm - vz * vz, 0.0)))     # the reachable edge
    return vy, np.arctan2(vz, vy) + np.arccos(fast_clip(arm / np.maximum(np.hypot(vy, vz), DIVIDE_GUARD), -1.0, 1.0))


def _nominal_lateral_m(geo: CrawlGeometry, p: CrawlParams) -> np.ndarray:
    """(4,) the wheel centres' nominal lateral place [m] (base frame): the design's, ``stance_width_m`` outwards."""
    return geo.lateral_m + geo.side * p.stance_width_m


def _base_height(p: CrawlParams, base_height_m) -> float | np.ndarray:
    """``p.base_height_m``, or each robot's ``base_height_m`` (B,) as a (B, 1) column."""
    return p.base_height_m if base_height_m is None else np.asarray(base_height_m, float)[:, None]


def _centre_and_haa(geo: CrawlGeometry, p: CrawlParams, lift_m, lateral_m, base_height_m):
    """(B, 4, 3) wheel centres and (B, 4) HAA angles [rad] for centre targets (see :func:`wheel_centre_m`)."""
    c = geo.chain
    z = geo.wheel_radius_m - _base_height(p, base_height_m) + lift_m  # base origin = the hip's height
    y = _nominal_lateral_m(geo, p)[None, :] + lateral_m
    vz = z - c.haa_origin_m[None, :, 2]
    vy, haa = _haa_rad(geo, y - c.haa_origin_m[None, :, 1], vz)
    dz = (np.cos(haa) * vz - np.sin(haa) * vy) - c.hfe_offset_m[None, :, 2]              # hip frame, below the HFE
    dx = np.sqrt(np.maximum(geo.thigh_m[None, :] ** 2 - dz ** 2, 0.0))
    out = np.empty(vy.shape + (3,))
    out[..., 0] = geo.hip_xz_m[None, :, 0] + np.where(FRONT, 1.0, -1.0)[None, :] * dx
    out[..., 1] = vy + c.haa_origin_m[None, :, 1]
    out[..., 2] = z
    return out, haa


def ground_lateral_m(geo: CrawlGeometry, p: CrawlParams, lateral_m, base_height_m=None) -> np.ndarray:
    """(B, 4) sideways place [m] (from the nominal) of the ground point of wheels whose centres are ``lateral_m``
    (B, 4) sideways of the nominal: a wheel rolled by the HAA by ``q`` leans on its rim ``r sin q`` outwards of
    its centre, and turning the HAA rolls it over that rim (the centre moves ``r dq`` sideways over a fixed ground
    point: sweeping the centres alone overshot a 0.1 m/s command by half)."""
    centres, haa = _centre_and_haa(geo, p, 0.0, lateral_m, base_height_m)
    return centres[..., 1] - _nominal_lateral_m(geo, p)[None, :] + geo.wheel_radius_m * np.sin(haa)


def wheel_centre_m(geo: CrawlGeometry, p: CrawlParams, lift_m: np.ndarray, lateral_m: np.ndarray,
                   base_height_m: np.ndarray | None = None, ground: bool = False) -> np.ndarray:
    """(B, 4, 3) wheel-centre targets in the base frame: ``lift_m`` (B, 4) above rolling height, ``lateral_m``
    (B, 4) sideways of the nominal. Every target is reachable: a point on the KFE axis has two DoF (HAA, HFE), so
    its height and lateral place fix the HAA, and the fore-aft place is the one the thigh then reaches. At the
    crawl's height the hip is barely above the wheel centre, so a wheel reaches only ~2 mm inwards of its nominal
    place (a target further in was clipped by the IK to a ~17 deg HAA roll that dropped the base on the ground
    under any lateral or yaw command): inward targets are held at the reachable edge. ``base_height_m`` (B,)
    the base height of each robot (default ``p.base_height_m``; the steering height, :func:`steer_height_m`).
    With ``ground``, ``lateral_m`` places the wheel's ground point instead (:func:`ground_lateral_m`, solved
    for the centre at rolling height by three secant steps from the centre's own place)."""
    lateral_m = np.asarray(lateral_m, float)
    if ground:
        vz = geo.wheel_radius_m - _base_height(p, base_height_m) - geo.chain.haa_origin_m[None, :, 2]
        y0 = (_nominal_lateral_m(geo, p) - geo.chain.haa_origin_m[:, 1])[None, :]
        goal = y0 + lateral_m                                         # the ground point from the HAA axis

        def miss(vy):
            edge, haa = _haa_rad(geo, vy, vz)
            return edge + geo.wheel_radius_m * np.sin(haa) - goal

        a = goal
        fa = miss(a)
        b = a - fa
        fb = miss(b)
        for _ in range(3):
            den = fb - fa
            ok = np.abs(den) > ZERO_NORM
            a, fa, b = b, fb, b - np.where(ok, fb * (b - a) / np.where(ok, den, 1.0), 0.0)
            fb = miss(b)
        lateral_m = b - y0
    return _centre_and_haa(geo, p, lift_m, lateral_m, base_height_m)[0]


def contact_jacobian(geo: CrawlGeometry, q: np.ndarray) -> np.ndarray:
    """(..., 4, 3, 3) Jacobian [m/rad] of the wheel's material point at its contact (``r`` below the centre,
    level base): the centre's plus each joint axis crossed with the centre-to-contact vector."""
    j = jacobian(geo.chain, q, geo.wheel_m)
    r, c = geo.wheel_radius_m, np.cos(q[..., 0])
    # x x (0, 0, -r) = (0, r, 0); (0, cos, sin) x (0, 0, -r) = (-r cos, 0, 0) (the HFE / KFE axis after the HAA)
    extra = np.zeros(q.shape[:-1] + (3, 3))
    extra[..., 1, 0] = r
    extra[..., 0, 1] = extra[..., 0, 2] = -r * c
    return j + extra


def _hermite(u, s0, s1, m0, m1):
    u2, u3 = u * u, u * u * u
    return (2 * u3 - 3 * u2 + 1) * s0 + (u3 - 2 * u2 + u) * m0 + (-2 * u3 + 3 * u2) * s1 + (u3 - u2) * m1


def swing_shank_rad(u: np.ndarray, s_lo, s_start, omega, t_sw_s: float, roll_in: float) -> np.ndarray:
    """Shank angle in swing at ``u`` in [0, 1]: from rest at ``s_lo`` back on a cubic, then for the last
    ``roll_in`` of the swing turning at the rolling rate ``omega`` into ``s_start`` (where stance begins). A wheel
    that meets the ground early then already rolls at the ground speed: with the cubic alone it spun backwards
    late in the swing and braked the robot to a stop at every touchdown (measured up 20 deg)."""
    u_w = 1.0 - roll_in
    s_w = s_start - omega * t_sw_s * roll_in
    v = fast_clip(u / max(u_w, 1e-9), 0.0, 1.0)
    cubic = _hermite(v, s_lo, s_w, 0.0, omega * t_sw_s * u_w)
    return np.where(u < u_w, cubic, s_start - omega * t_sw_s * (1.0 - u))


def crawl_phase(p: CrawlParams, t_s: np.ndarray) -> np.ndarray:
    """(B, 4) phase in [0, 1) of each leg; stance while phase < duty."""
    offset = CRAWL_PHASE + np.where(FRONT, 0.0, p.diagonal_lag)
    return np.mod(np.asarray(t_s, float)[:, None] / p.period_s - offset[None, :], 1.0)


def nominal_wheel_xy_m(geo: CrawlGeometry, p: CrawlParams) -> np.ndarray:
    """(4, 2) wheel-centre x, y [m] (base frame) at rolling height and the nominal lateral place."""
    return wheel_centre_m(geo, p, np.zeros((1, 4)), np.zeros((1, 4)))[0, :, :2]


def crawl_targets(p: CrawlParams, geo: CrawlGeometry, t_s: np.ndarray, command: np.ndarray,
                  yaw_rate: np.ndarray, s_contact: np.ndarray, lift_side: np.ndarray,
                  max_lateral_m_s: float | np.ndarray = np.inf, nominal_xy_m: np.ndarray | None = None,
                  base_height_m: np.ndarray | None = None, reach_m: tuple | None = None):
    """Wheel-centre targets (B, 4, 3) [m] (base frame), shank angles (B, 4) [rad] and the stance mask (B, 4).

    ``command`` (B, 3) (vx, vy, yaw rate), ``yaw_rate`` (B,) the rate to track; ``s_contact``/``lift_side``
    from :func:`foot_contact_angle_rad` (on the branch the controller unwrapped them to); ``max_lateral_m_s``
    (scalar or (B, 1)) caps each hip's sideways speed (:attr:`CrawlLimits.max_lateral_m_s`: its sweep's reach);
    ``nominal_xy_m`` (4, 2) the wheel centres' nominal places, :func:`nominal_wheel_xy_m` (computed here if
    None); ``base_height_m`` (B,) each robot's base height (default ``p.base_height_m``) and ``reach_m`` its
    wheels' usable (inward, outward) reach [m] from the nominal place, each (B, 1) (:func:`steer_height_m`;
    None: no inward reach, any outward one).
    """
    phase = crawl_phase(p, t_s)
    stance = phase < p.duty
    t_st, t_sw = p.duty * p.period_s, (1.0 - p.duty) * p.period_s
    xy = nominal_wheel_xy_m(geo, p) if nominal_xy_m is None else nominal_xy_m
    v_hip = np.stack([command[:, None, 0] - yaw_rate[:, None] * xy[None, :, 1],
                      command[:, None, 1] + yaw_rate[:, None] * xy[None, :, 0]], axis=-1)      # (B, 4, 2)
    omega = v_hip[..., 0] / geo.wheel_radius_m                                                  # rolling rate
    u_st = phase / p.duty
    u_sw = fast_clip((phase - p.duty) / (1.0 - p.duty), 0.0, 1.0)
    # the lateral sweep: the wheel stays put on the ground as the hip passes it sideways, from +sweep / 2 to
    # -sweep / 2 about a centre ``mid`` (outwards +) kept inside the wheel's reach [-inward, outward]
    sweep = fast_clip(v_hip[..., 1], -max_lateral_m_s, max_lateral_m_s) * t_st
    half = 0.5 * np.abs(sweep)
    inward, outward = (0.0, np.inf) if reach_m is None else reach_m
    mid = np.minimum(np.maximum(0.0, half - inward), outward - half)
    side = geo.side[None, :]
    blend = 0.5 - 0.5 * np.cos(np.pi * u_sw)
    lateral = side * mid + np.where(stance, sweep * (0.5 - u_st), sweep * (blend - 0.5))
    lift = np.where(stance, 0.0, p.step_height_m * np.sin(np.pi * u_sw) ** 2)
    B = len(lateral)
    h = None if base_height_m is None else np.tile(np.asarray(base_height_m, float), 3)
    both = wheel_centre_m(geo, p, np.concatenate([lift, np.zeros((2 * B, 4))]),
                          np.concatenate([lateral, side * mid + 0.5 * sweep, side * mid - 0.5 * sweep]), h,
                          ground=True)
    centres, x_start, x_end = both[:B], both[B:2 * B, :, 0], both[2 * B:, :, 0]
    # a sideways wheel centre also moves fore-aft in the base frame (a point on the KFE axis has two DoF): the
    # stance rolls the wheel by that too, so that it does not skid; the foot's contact angle bounds the roll's
    # both ends (the shift is monotonic over the stance)
    shift = (centres[..., 0] - x_start) / geo.wheel_radius_m
    roll = omega * t_st + (x_end - x_start) / geo.wheel_radius_m
    s_start = s_contact[None, :] + lift_side[None, :] * np.maximum(0.0, -lift_side[None, :] * roll)
    s_sw = swing_shank_rad(u_sw, s_start + roll, s_start, omega, t_sw, p.roll_in)
    s = np.where(stance, s_start + omega * t_st * u_st + shift, s_sw)
    return centres, s, stance


def joint_targets(geo: CrawlGeometry, centres: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(B, 4, 3) joint angles: HAA, HFE put the wheel centre on its target, KFE makes the shank angle ``s``."""
    q, _ = inverse(geo.chain, centres, geo.wheel_m, np.ones(4))
    q[..., 2] = s - q[..., 1]
    return q


def weight_feedforward_rad(geo: CrawlGeometry, q: np.ndarray, stance: np.ndarray, gravity_base_m_s2: np.ndarray,
                           mass_kg: float, kp_nm_rad: float) -> np.ndarray:
    """(B, 4, 3) target offsets [rad]: the stance wheels share ``m g`` equally at their contact points
    (``tau = J_c^T m g / n``, as the trot's feet); the KFE part is the rolling torque a slope needs."""
    share = stance / np.maximum(stance.sum(axis=1, keepdims=True), 1)
    force = mass_kg * gravity_base_m_s2[:, None, :] * share[..., None]
    tau = np.einsum("blij,bli->blj", contact_jacobian(geo, q), force)
    return tau / kp_nm_rad


# ------------------------------------------------------------------------------------------------ limits
@dataclass(frozen=True)
class CrawlLimits:
    """Where one design stands against the crawl's limits (SI). ``binding``: the first limit violated, or None."""

    wheel_radius_m: float
    thigh_angle_rad: float       # thigh below the horizontal in stance (asin((h - r) / L))
    clearance_m: float           # least base / drive / shin distance to the ground in the stance pose
    clearance_geom: str
    min_stance_legs: int
    hfe_torque_nm: float         # the stance load on the thigh lever with the fewest legs down (a peak: the
                                 # limit binds on the cycle's mean stance count, 4 duty)
    max_speed_m_s: float         # fastest command the swing's KFE rate allows (and max_speed_m_s)
    speed_limit: str             # "kfe_speed" or "max_speed_m_s"
    max_lateral_m_s: float       # fastest sideways hip speed (vy, and yaw rate x the hip's fore-aft place): the
                                 # stance sweeps a wheel's ground point by v T_stance within its reach at the top
                                 # steering height (steer_table_m), kept to min_clearance_m
    max_yaw_rate_rad_s: float    # fastest yaw command: max_lateral_m_s at the farthest hip (and max_yaw_rate_rad_s)
    binding: str | None
    detail: str
    #: the steering heights (K,) [m] from base_height_m up and, at each, the wheels' usable (share applied)
    #: inward and outward reach (K,) [m] from the nominal place: what :func:`steer_height_m` interpolates
    steer_table_m: tuple = ((), (), ())
    steer_limit: str = ""        # what bounds the sideways reach at the top steering height (see crawl_limits)


def _min_stance_legs(p: CrawlParams) -> int:
    t = np.linspace(0.0, p.period_s, 2001, endpoint=False)
    return int((crawl_phase(p, t) < p.duty).sum(axis=1).min())


def _stance_clearance(model: mujoco.MjModel, geo: CrawlGeometry, p: CrawlParams, s_contact: np.ndarray,
                      outward_m: float = 0.0):
    """(least distance, geom name) of the robot's collision geoms other than feet and wheels to level ground
    (the plane z = 0, whatever the model's terrain), the base level at the gait's height, every leg at its
    foot-contact stance, its wheel ``outward_m`` outwards of the nominal place."""
    classes = classify_geoms(model)
    centres = wheel_centre_m(geo, p, np.zeros((1, 4)), outward_m * geo.side[None, :])
    q = joint_targets(geo, centres, s_contact[None, :])[0]
    data = mujoco.MjData(model)
    free = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)[0]
    a = model.jnt_qposadr[free]
    data.qpos[a:a + 7] = [0.0, 0.0, p.base_height_m, 1.0, 0.0, 0.0, 0.0]
    for k, leg in enumerate(LEGS):
        for j, joint in enumerate(("HAA", "HFE", "KFE")):
            data.qpos[model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{leg}_{joint}")]] = q[k, j]
    mujoco.mj_kinematics(model, data)
    best, name = np.inf, ""
    collides = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    for g in np.flatnonzero(classes.robot & collides & (classes.foot_leg < 0) & (classes.knee_leg < 0)):
        d = _lowest_z_m(model, data, int(g))                       # the ground: the level plane z = 0
        if d < best:
            best, name = d, mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or f"geom{g}"
    return float(best), name


def _max_outward_m(model: mujoco.MjModel, geo: CrawlGeometry, p: CrawlParams, s_contact: np.ndarray,
                   upper_m: float = 0.1, direction: float = 1.0) -> float:
    """Furthest outward (``direction`` -1: inward) place [m] of the wheels (all at once, at most ``upper_m``)
    that keeps ``min_clearance_m`` in the stance: an outward wheel rolls the leg out by its HAA and lowers the KFE
    drive (paper design at 0.13 m: 5 mm out rolls it 6.5 deg, 2 cm out puts the drive on the ground). Bisection
    to 0.1 mm."""
    lo, hi = 0.0, upper_m
    if _stance_clearance(model, geo, p, s_contact, lo)[0] < p.min_clearance_m:
        return 0.0
    if _stance_clearance(model, geo, p, s_contact, direction * hi)[0] >= p.min_clearance_m:
        return hi
    while hi - lo > 1e-4:
        mid = 0.5 * (lo + hi)
        ok = _stance_clearance(model, geo, p, s_contact, direction * mid)[0] >= p.min_clearance_m
        lo, hi = (mid, hi) if ok else (lo, mid)
    return lo


def _inward_reach_m(geo: CrawlGeometry, p: CrawlParams) -> float:
    """How far [m] every wheel centre reaches inwards of its nominal place at ``p.base_height_m`` with its height
    kept: the centre lies ``arm`` from the HAA axis at least (HAA -> HFE -> KFE -> wheel, lateral), so at a height
    ``dz`` below that axis it reaches in to ``sqrt(arm^2 - dz^2)``: 2 mm at 0.13 m on the paper design, 5 cm at
    0.25 m (:func:`wheel_centre_m`'s reachable edge)."""
    side = geo.side
    edge = wheel_centre_m(geo, p, np.zeros((1, 4)), -side[None, :])[0, :, 1]              # clipped to the edge
    nominal = wheel_centre_m(geo, p, np.zeros((1, 4)), np.zeros((1, 4)))[0, :, 1]
    return float(np.min(side * (nominal - edge)))


def _steer_table(model: mujoco.MjModel, geo: CrawlGeometry, p: CrawlParams, s_contact: np.ndarray,
                 count: int = 7) -> tuple[tuple, str]:
    """((heights, inward, outward) (K,) [m], the name of what bounds the reach at the top height): the wheels'
    usable sideways reach (``LATERAL_REACH_SHARE`` of the clearance- or IK-limited one) at base heights from
    ``base_height_m`` up to ``steer_height_m``. A height whose thigh cannot reach the wheel (``reach``) or whose
    nominal stance loses the clearance ends the table."""
    from dataclasses import replace

    rows, limit = [], "steer_height_m"
    for h in np.linspace(p.base_height_m, max(p.steer_height_m, p.base_height_m), count):
        q = replace(p, base_height_m=float(h))
        if h - geo.wheel_radius_m >= STEER_REACH_SHARE * float(geo.thigh_m.min()):
            limit = "reach"
            break
        if _stance_clearance(model, geo, q, s_contact)[0] < p.min_clearance_m:
            limit = "clearance"
            break
        kinematic = _inward_reach_m(geo, q)
        inward = LATERAL_REACH_SHARE * _max_outward_m(model, geo, q, s_contact, upper_m=kinematic, direction=-1.0)
        outward = LATERAL_REACH_SHARE * _max_outward_m(model, geo, q, s_contact)
        side = geo.side[None, :]
        reach = side * ground_lateral_m(geo, q, np.concatenate([-inward * side, outward * side]))   # ground points
        rows.append((float(h), float(-reach[0].max()), float(reach[1].min())))
        if p.steer_height_m <= p.base_height_m:
            break
    return (tuple(tuple(c) for c in zip(*rows)) if rows else ((), (), ())), limit


def steer_height_m(table: tuple, sweep_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(base height, usable inward reach, outward reach) (B,) [m] for stances that sweep each robot's wheels
    ``sweep_m`` (B,) [m] sideways: the lowest height of the table (:attr:`CrawlLimits.steer_table_m`) whose reach
    spans the sweep (the base height for none; the top height beyond). Linear in between."""
    h, inward, outward = (np.asarray(c, float) for c in table)
    span = inward + outward
    height = np.interp(sweep_m, span, h)
    return height, np.interp(height, h, inward), np.interp(height, h, outward)


def _swing_rate_per_speed(p: CrawlParams, geo: CrawlGeometry) -> float:
    """Peak shank rate in swing [rad/s] per m/s of forward command (:func:`swing_shank_rad`)."""
    u = np.linspace(0.0, 1.0, 401)
    t_st, t_sw = p.duty * p.period_s, (1.0 - p.duty) * p.period_s
    omega = 1.0 / geo.wheel_radius_m
    s = swing_shank_rad(u, omega * t_st, 0.0, omega, t_sw, p.roll_in)
    return float(np.max(np.abs(np.gradient(s, u * t_sw))))


def crawl_limits(model: mujoco.MjModel, p: CrawlParams | None = None) -> CrawlLimits:
    """Check a design against the crawl (see the module docstring). Raises CrawlLimitError only for a design
    without knee wheels; otherwise ``binding`` names the violated limit (None: the design can crawl)."""
    p = p if p is not None else load_gait("crawl")
    geo = crawl_geometry(model)
    dz = p.base_height_m - geo.wheel_radius_m                       # hip above the wheel centre
    thigh = float(geo.thigh_m.min())
    angle = float(np.arcsin(np.clip(dz / thigh, -1.0, 1.0)))
    s_c, _ = foot_contact_angle_rad(geo, p.foot_press_m)
    n_min = _min_stance_legs(p)
    mass = float(model.body_subtreemass[1])
    g = float(np.linalg.norm(model.opt.gravity)) or 9.81
    lever = np.sqrt(max(thigh ** 2 - dz ** 2, 0.0))
    tau = float(mass * g / max(n_min, 1) * lever)
    n_mean = 4.0 * p.duty
    tau_mean = float(mass * g / n_mean * lever)
    rate = _swing_rate_per_speed(p, geo)
    v_kfe = p.kfe_speed_limit_rad_s / rate
    vmax, vname = (v_kfe, "kfe_speed") if v_kfe < p.max_speed_m_s else (p.max_speed_m_s, "max_speed_m_s")
    v_lat, yaw_max = 0.0, 0.0
    binding, detail, table, steer_limit = None, "", ((), (), ()), ""
    off = float(np.hypot(geo.wheel_m[:, 0], geo.wheel_m[:, 2]).max())
    if off > 1e-6:                                   # the KFE then swings the wheel centre instead of rolling it
        binding, detail = "wheel_offset", f"the wheel centre is {off * 1e3:.1f} mm off the KFE axis (the crawl rolls a centred wheel)"
        clear, cname = np.nan, ""
    elif abs(dz) >= thigh:
        binding, detail = "reach", (f"base_height_m {p.base_height_m:g} is {dz:.3f} m above the wheel centre "
                                    f"(r {geo.wheel_radius_m:.3f} m); a thigh reaches {thigh:.3f} m")
        clear, cname = np.nan, ""
    else:
        clear, cname = _stance_clearance(model, geo, p, s_c)
        table, steer_limit = _steer_table(model, geo, p, s_c)
        if table[0]:
            span = table[1][-1] + table[2][-1]
            v_lat = min(span / (p.duty * p.period_s), vmax)
            yaw_max = min(v_lat / float(np.abs(nominal_wheel_xy_m(geo, p)[:, 0]).max()), p.max_yaw_rate_rad_s)
        if clear < p.min_clearance_m:
            binding, detail = "clearance", (f"{cname} is {clear * 1e3:.1f} mm above the ground in the stance "
                                            f"(min_clearance_m {p.min_clearance_m:g}, base {p.base_height_m:g} m, "
                                            f"wheel r {geo.wheel_radius_m:.3f} m)")
        elif tau_mean > p.torque_limit_nm:
            binding, detail = "hfe_torque", (f"{n_mean:.2f} stance legs on average carry {mass * g:.0f} N on a "
                                             f"{lever:.3f} m thigh lever: {tau_mean:.1f} N m > torque_limit_nm "
                                             f"{p.torque_limit_nm:g}")
    return CrawlLimits(geo.wheel_radius_m, angle, clear, cname, n_min, tau, vmax, vname, v_lat, yaw_max, binding,
                       detail, table, steer_limit)


# -------------------------------------------------------------------------------------------- controller
class CrawlController:
    """The crawl as a controller of the closed-loop engine (``control_hz``, ``reset(obs, cases)``, ``__call__``).

    State per robot: the gait clock's start, the start pose it blends from (``start_s``), the heading to hold
    and the filtered command. ``limits`` is the design's :class:`CrawlLimits`; ``from_model`` refuses a design
    whose limit binds (:class:`CrawlLimitError`, naming it), and commands are scaled to ``limits.max_speed_m_s``
    (speed and the fastest wheel), ``limits.max_lateral_m_s`` (vy and yaw at the farthest hip) and
    ``limits.max_yaw_rate_rad_s`` (:meth:`_command`); the heading hold's yaw rate is clipped to what the robot's
    steering height reaches."""

    #: the Observation fields ``__call__`` reads (the engine builds only these between periods; ``reset`` sees all)
    observes = frozenset({"time_s", "command", "base_quat_wxyz", "projected_gravity_b"})

    def __init__(self, geo: CrawlGeometry, params: CrawlParams, mass_kg: float, kp_nm_rad: float,
                 limits: CrawlLimits | None = None, gravity_m_s2: float = 9.81):
        self.geo, self.p, self.limits = geo, params, limits
        self.mass_kg, self.kp_nm_rad, self.g_m_s2 = float(mass_kg), float(kp_nm_rad), float(gravity_m_s2)
        self.control_hz = float(params.control_hz)
        self.max_speed_m_s = limits.max_speed_m_s if limits is not None else params.max_speed_m_s
        self.max_lateral_m_s = limits.max_lateral_m_s if limits is not None else np.inf
        self.max_yaw_rate_rad_s = limits.max_yaw_rate_rad_s if limits is not None else params.max_yaw_rate_rad_s
        self._s_c, self._side = foot_contact_angle_rad(geo, params.foot_press_m)
        self._xy = nominal_wheel_xy_m(geo, params)
        # the steering heights and their reach (without limits: the base height only, no inward reach)
        self._table = limits.steer_table_m if limits is not None and limits.steer_table_m[0] else \
            ((params.base_height_m,), (0.0,), (np.inf,))
        self._x_far, self._y_far = (float(a) for a in np.abs(self._xy).max(axis=0))

    @staticmethod
    def default_control_hz() -> float:
        """The crawl's control rate from ``cad/gaits.toml`` (the engine needs it before it binds the model)."""
        return load_gait("crawl").control_hz

    @classmethod
    def from_model(cls, model, params: CrawlParams | None = None, control_hz: float | None = None,
                   check: bool = True) -> "CrawlController":
        p = params if params is not None else load_gait("crawl")
        if control_hz is not None:
            from dataclasses import replace

            p = replace(p, control_hz=float(control_hz))
        limits = crawl_limits(model, p)
        if check and limits.binding is not None:
            raise CrawlLimitError(f"crawl: this design cannot crawl: {limits.binding} binds: {limits.detail}")
        return cls(crawl_geometry(model), p, float(model.body_subtreemass[1]), float(model.actuator_gainprm[0, 0]),
                   limits, float(np.linalg.norm(model.opt.gravity)))

    def _command(self, obs) -> np.ndarray:
        """(B, 3) the command scaled as a whole (its direction kept: a turn keeps its radius) by the largest factor
        <= 1 that keeps the speed, the fastest wheel's rolling speed (``|vx| + |yaw| y``: the swing's KFE rate),
        the farthest hip's sideways speed (``|vy| + |yaw| x``: the stances' reach at the top steering height) and
        the yaw rate within the design's limits (:class:`CrawlLimits`)."""
        c = np.array(obs.command, float)
        vx, vy, yaw = np.abs(c[:, 0]), np.abs(c[:, 1]), np.abs(c[:, 2])
        v_max = max(self.max_speed_m_s, ZERO_NORM)
        demand = np.maximum(np.maximum(np.hypot(vx, vy), vx + yaw * self._y_far) / v_max,
                            np.maximum((vy + yaw * self._x_far) / max(self.max_lateral_m_s, ZERO_NORM),
                                       yaw / max(self.max_yaw_rate_rad_s, ZERO_NORM)))
        return c / np.maximum(demand, 1.0)[:, None]

    def reset(self, obs, cases=None) -> None:
        self._t0 = np.asarray(obs.time_s, float).copy()
        self._yaw0 = yaw_of(obs.base_quat_wxyz)
        self._cmd = np.zeros((len(self._t0), 3))
        q0 = np.asarray(obs.joint_pos_rad, float).reshape(-1, 4, 3)
        self._q0 = q0
        # the contact angles on the branch (2 pi turns) nearest each robot's start shank angle
        s0 = q0[..., 1] + q0[..., 2]
        self._s_branch = self._s_c[None, :] + 2 * np.pi * np.round((s0 - self._s_c[None, :]) / (2 * np.pi))

    def __call__(self, obs) -> np.ndarray:
        p, dt = self.p, 1.0 / self.control_hz
        t = np.asarray(obs.time_s, float) - self._t0
        t_gait = np.maximum(t - p.start_s, 0.0)
        started = t >= p.start_s
        # the filter starts with the gait: filtering from t = 0 made the command jump at start_s
        self._cmd = first_order(self._cmd, np.where(started[:, None], self._command(obs), 0.0), dt,
                                p.command_filter_s)
        cmd = self._cmd
        # the steering height: the lowest base height whose wheels reach the stance's commanded sideways sweep
        t_st = p.duty * p.period_s
        need = np.abs(cmd[:, 1:2] + cmd[:, 2:3] * self._xy[None, :, 0]).max(axis=1) * t_st
        height, inward, outward = steer_height_m(self._table, need)
        max_lat = np.minimum((inward + outward) / t_st, self.max_lateral_m_s)[:, None]        # (B, 1)
        max_yaw = np.minimum(max_lat[:, 0] / self._x_far, self.max_yaw_rate_rad_s)
        yaw_rate = heading_yaw_rate(p, cmd, yaw_of(obs.base_quat_wxyz),
                                    self._yaw0 + t_gait * cmd[:, 2])
        yaw_rate = np.where(started, fast_clip(yaw_rate, -max_yaw, max_yaw), 0.0)
        # half a control period ahead: a held target then leads a rolling joint as much as it lags
        centres, s, stance = crawl_targets(p, self.geo, t_gait + 0.5 * dt * started, cmd, yaw_rate,
                                           self._s_branch[0], self._side, max_lat, self._xy, height,
                                           (inward[:, None], outward[:, None]))
        s = s + (self._s_branch - self._s_branch[0:1])
        q = joint_targets(self.geo, centres, s)
        stance = stance | ~started[:, None]
        # the start: a smooth blend from the start posture to the gait's first pose, every wheel down
        u = fast_clip(t / max(p.start_s, 1e-9), 0.0, 1.0)[:, None, None]
        w = u ** 3 * (10.0 - 15.0 * u + 6.0 * u ** 2)
        q = np.where(started[:, None, None], q, (1.0 - w) * self._q0 + w * q)
        g_now = np.asarray(obs.projected_gravity_b, float) * self.g_m_s2
        q = q + weight_feedforward_rad(self.geo, q, stance, g_now, self.mass_kg, self.kp_nm_rad)
        return q.reshape(len(t), 12)

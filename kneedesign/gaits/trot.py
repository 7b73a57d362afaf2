"""Trot: diagonal pairs, feet only, Raibert foot placement, yaw-rate and heading control; vectorised over B robots.

Foot targets are written in the base frame for the *desired* attitude (level with the support: z straight down
the base's z axis), never rotated by the measured roll and pitch, so the position servos give the base its
attitude stiffness. Each leg's phase runs 0 -> 1 over ``period_s``; the leg is in stance for phase < ``duty``.
In stance the foot moves backwards at the commanded velocity of its hip (linear plus yaw) from where it
touched down; in swing it moves from its lift-off point to the Raibert touchdown point
``+v T_stance / 2 + k (v_measured - v_command)`` (bounded by ``raibert_max_m``), with a half-sine lift of
``step_height_m``.

The touchdown point is *latched* at touchdown (:class:`TrotController` keeps it): a stance trajectory that
restarted from the nominal ``+v T_stance / 2`` would pull every new stance foot back by the Raibert shift,
moving the base by ``k (v - v_command)`` per step, i.e. by about ``k / (T/2)`` = 0.9 of the velocity error per
second: a near-unit positive feedback that walked the robot downhill on a slope (0.25 m/s at zero command up
20 deg). Stateless calls (no ``touchdown_m``) keep the stance on the nominal stride. The yaw rate is the command
plus a heading hold on the integral of the commanded rate, stiffer for the first ``start_heading_s`` (the
controller's clock): landing from the start drop and accelerating from rest to the command yawed 2 of 128 flat
robots 11-12 deg within 0.6 s at 1 /s (7.8 deg at most with 3 /s for 1 s); 3 /s throughout made more robots
fall on slopes. Joint targets come from the closed-form IK of :mod:`kneedesign.gaits.kinematics`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kneedesign.gaits.kinematics import FixedPointIK, LegChain, inverse, joint_torques_nm, shank_point_m
from kneedesign.gaits.params import TrotParams, load_gait

#: Phase offsets of LF, RF, LH, RH: diagonal pairs (LF+RH, RF+LH) half a period apart.
TROT_PHASE = np.array([0.0, 0.5, 0.5, 0.0])
#: Knee branch of the walking legs (sign of q_kfe - psi): front knees bend backwards, hind knees forwards.
WALK_KNEE_SIGN = np.array([-1.0, -1.0, 1.0, 1.0])


@dataclass(frozen=True)
class GaitGeometry:
    """What the gait needs of one design: the leg chain and the foot point in the shank frame."""

    chain: LegChain
    foot_m: np.ndarray          # (4, 3) foot centre in the shank frames
    nominal_xy_m: np.ndarray    # (4, 2) foot under its hip in the base frame at q = 0


def gait_geometry(chain: LegChain, foot_m: np.ndarray) -> GaitGeometry:
    lateral = chain.haa_origin_m[:, 1] + chain.hfe_offset_m[:, 1] + chain.kfe_offset_m[:, 1] + foot_m[:, 1]
    hip_x = chain.haa_origin_m[:, 0] + chain.hfe_offset_m[:, 0]
    return GaitGeometry(chain, foot_m, np.stack([hip_x, lateral], axis=1))


def yaw_of(quat_wxyz: np.ndarray) -> np.ndarray:
    q = np.asarray(quat_wxyz, float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def heading_yaw_rate(p: TrotParams, command: np.ndarray, yaw: np.ndarray, yaw_target: np.ndarray,
                     gain_1_s: np.ndarray | float | None = None) -> np.ndarray:
    """(B,) yaw rate [rad/s]: command plus the heading hold (gain ``gain_1_s``, (B,) or scalar; default
    ``p.heading_gain_1_s``), clipped."""
    err = np.arctan2(np.sin(yaw_target - yaw), np.cos(yaw_target - yaw))
    gain = p.heading_gain_1_s if gain_1_s is None else gain_1_s
    return np.minimum(np.maximum(command[:, 2] + gain * err, -p.max_yaw_rate_rad_s), p.max_yaw_rate_rad_s)


def support_shift_m(p: TrotParams, gravity_base: np.ndarray) -> np.ndarray:
    """(B, 2) shift [m] of every foot in the base frame that puts the support centre under the CoM along gravity.

    ``gravity_base`` (B, 3) is the (filtered) unit gravity direction in the base frame; on a slope whose normal is
    the base z axis the CoM's gravity line meets the ground ``h tan(slope)`` downhill of the base.
    """
    g = np.asarray(gravity_base, float)
    return p.base_height_m * g[:, :2] / np.maximum(-g[:, 2:3], 0.2)


def trot_foot_targets(p: TrotParams, geo: GaitGeometry, t_s: np.ndarray, command: np.ndarray,
                      yaw_rate: np.ndarray, v_base: np.ndarray, shift_m: np.ndarray | None = None,
                      touchdown_m: np.ndarray | None = None, full: bool = False):
    """Foot targets (B, 4, 3) [m] in the base frame and the stance mask (B, 4).

    ``command`` (B, 3) = (vx, vy, yaw rate) in the base frame; ``yaw_rate`` (B,) the rate to track;
    ``v_base`` (B, 3) the measured base linear velocity in the base frame [m/s]; ``shift_m`` (B, 2) the support
    shift of :func:`support_shift_m` (none on flat ground); ``touchdown_m`` (B, 4, 2) the latched touchdown
    offsets of the legs' current (or, in swing, last) stance, from the nominal foot point (none: the nominal
    stride). With ``full`` also the touchdown offsets proposed now (B, 4, 2), for the caller to latch.
    """
    B = len(t_s)
    phase = np.mod(t_s[:, None] / p.period_s + TROT_PHASE[None, :], 1.0)
    stance = phase < p.duty
    t_stance = p.duty * p.period_s
    # hip velocity over the ground: v + w x r (planar), per leg
    r = geo.nominal_xy_m
    v_hip = np.stack([command[:, None, 0] - yaw_rate[:, None] * r[None, :, 1],
                      command[:, None, 1] + yaw_rate[:, None] * r[None, :, 0]], axis=-1)      # (B, 4, 2)
    half_stride = 0.5 * t_stance * v_hip
    s_st = phase / p.duty
    s_sw = np.clip((phase - p.duty) / (1.0 - p.duty), 0.0, 1.0)
    blend = 0.5 - 0.5 * np.cos(np.pi * s_sw)                                                 # smooth 0 -> 1
    raibert = np.clip(p.raibert_gain_s * (v_base[:, None, :2] - command[:, None, :2]),
                      -p.raibert_max_m, p.raibert_max_m)
    touchdown = half_stride + raibert
    start = half_stride if touchdown_m is None else touchdown_m
    # the stance sweep adds velocity feedback: a base lagging its command pushes its stance feet back faster
    sweep = 2.0 * half_stride + t_stance * p.velocity_gain * np.clip(command[:, None, :2] - v_base[:, None, :2],
                                                                      -0.5, 0.5)
    offset = np.where(stance[..., None], start - sweep * s_st[..., None],
                      (1.0 - blend[..., None]) * (start - sweep) + blend[..., None] * touchdown)
    lift = np.where(stance, 0.0, p.step_height_m * np.sin(np.pi * s_sw) ** 2)      # lands with zero speed
    side = np.sign(r[:, 1])
    xy = r[None] + offset + np.stack([np.zeros(4), side * p.stance_width_m], axis=-1)[None]
    if shift_m is not None:
        xy = xy + shift_m[:, None, :]
    z = np.broadcast_to(-p.base_height_m + lift, (B, 4))
    feet = np.concatenate([xy, z[..., None]], axis=-1)
    return (feet, stance, touchdown) if full else (feet, stance)


def weight_feedforward_rad(geo: GaitGeometry, q: np.ndarray, stance: np.ndarray, gravity_base_m_s2: np.ndarray,
                           mass_kg: float, kp_nm_rad: float, share: np.ndarray | None = None) -> np.ndarray:
    """(B, 4, 3) target offsets [rad] that make the position servos carry the weight on the stance feet.

    The stance legs share ``m g`` equally; the joint torques that hold it are ``tau = J^T (m g / n)`` (g the gravity
    vector in the base frame), and for a servo ``kp (q_target - q)`` the same torque at zero tracking error comes
    from the offset ``tau / kp``. Without it every new stance sags under its load, which walks the robot downhill.
    """
    if share is None:                 # equal shares (or ``share`` (B, 4), summing to 1 over the stance legs)
        share = stance / np.maximum(stance.sum(axis=1, keepdims=True), 1)
    force = mass_kg * gravity_base_m_s2[:, None, :] * share[..., None]                          # (B, 4, 3)
    return joint_torques_nm(geo.chain, q, geo.foot_m, force) / kp_nm_rad


def trot_joint_targets(p: TrotParams, geo: GaitGeometry, t_s, command, yaw_rate, v_base, shift_m=None,
                       gravity_base_m_s2=None, mass_kg: float = 0.0, kp_nm_rad: float = 1.0) -> np.ndarray:
    """(B, 12) joint position targets [rad], legs in LEGS order, (HAA, HFE, KFE) each.

    With ``gravity_base_m_s2`` (B, 3) and the robot's mass and servo gain, the stance legs get the weight
    feed-forward of :func:`weight_feedforward_rad`.
    """
    feet, stance = trot_foot_targets(p, geo, t_s, command, yaw_rate, v_base, shift_m)
    q, _ = inverse(geo.chain, feet, geo.foot_m, WALK_KNEE_SIGN)
    if gravity_base_m_s2 is not None:
        q = q + weight_feedforward_rad(geo, q, stance, gravity_base_m_s2, mass_kg, kp_nm_rad)
    return q.reshape(len(t_s), 12)


def first_order(prev: np.ndarray, new: np.ndarray, dt_s: float, tau_s: float) -> np.ndarray:
    """One step of a first-order low-pass filter (time constant ``tau_s``; 0: no filter)."""
    return new if tau_s <= 0.0 else prev + (new - prev) * min(1.0, dt_s / tau_s)


class TrotController:
    """The trot as a controller of the closed-loop engine (``control_hz``, ``reset(obs, cases)``, ``__call__``).

    State per robot (arrays over the batch): the gait clock's start, the heading to hold, the filtered velocity
    and gravity direction, the latched touchdown offsets and the last stance mask. The weight feed-forward
    uses ``mass_kg`` and the servo gain ``kp_nm_rad``. Joint order: LEGS order, (HAA, HFE, KFE) each (the
    MJCF's order).
    """

    #: the Observation fields it reads (the engine builds only these)
    observes = frozenset({"time_s", "command", "base_quat_wxyz", "base_lin_vel_b_m_s", "projected_gravity_b",
                          "foot_contact"})

    def __init__(self, geo: GaitGeometry, params: TrotParams, mass_kg: float, kp_nm_rad: float,
                 control_hz: float = 50.0, gravity_m_s2: float = 9.81):
        self.geo, self.p = geo, params
        self.mass_kg, self.kp_nm_rad, self.g_m_s2 = float(mass_kg), float(kp_nm_rad), float(gravity_m_s2)
        self.control_hz = float(control_hz)

    @classmethod
    def from_model(cls, model, params: TrotParams | None = None, control_hz: float = 50.0) -> "TrotController":
        """Geometry, mass, servo gain and |g| read from a compiled robot model (bodies/sites as the build writes)."""
        geo = gait_geometry(LegChain.from_model(model), shank_point_m(model, "foot"))
        return cls(geo, params if params is not None else load_gait("trot"), float(model.body_subtreemass[1]),
                   float(model.actuator_gainprm[0, 0]), control_hz, float(np.linalg.norm(model.opt.gravity)))

    def reset(self, obs, cases=None) -> None:
        B = len(obs.time_s)
        self._t0 = np.asarray(obs.time_s, float).copy()
        self._yaw0 = yaw_of(obs.base_quat_wxyz)
        self._v = np.asarray(obs.base_lin_vel_b_m_s, float).copy()
        self._g = np.asarray(obs.projected_gravity_b, float).copy()
        self._td = None
        self._stance = np.ones((B, 4), bool)
        p, r = self.p, self.geo.nominal_xy_m
        self._ik = FixedPointIK(self.geo.chain, self.geo.foot_m, WALK_KNEE_SIGN)
        self._rx, self._ry = r[:, 0], r[:, 1]
        self._width_y = np.sign(r[:, 1]) * p.stance_width_m
        self._a_v = 1.0 if p.velocity_filter_s <= 0.0 else min(1.0, 1.0 / self.control_hz / p.velocity_filter_s)
        self._a_g = 1.0 if p.gravity_filter_s <= 0.0 else min(1.0, 1.0 / self.control_hz / p.gravity_filter_s)

    def __call__(self, obs) -> np.ndarray:
        """(B, 12) joint targets: the steps of :func:`trot_foot_targets` (stance, the Raibert touchdown latched
        at touchdown, the stance sweep with velocity feedback, the swing blend and lift), the touchdown search,
        :class:`FixedPointIK` and the weight feed-forward, fused into one pass over x and y components (the
        controller runs every control period: its cost is mostly the count of numpy calls)."""
        p = self.p
        t = obs.time_s - self._t0
        command = obs.command
        cx, cy = command[:, 0:1], command[:, 1:2]                                   # (B, 1)
        v = self._v = self._v + (obs.base_lin_vel_b_m_s - self._v) * self._a_v       # first_order
        g_now = obs.projected_gravity_b
        g = self._g = self._g + (g_now - self._g) * self._a_g
        # a stiffer heading hold while the robot lands and accelerates from rest (the start's yaw transient)
        gain = np.where(t < p.start_heading_s, p.start_heading_gain_1_s, p.heading_gain_1_s)
        yaw_rate = heading_yaw_rate(p, command, yaw_of(obs.base_quat_wxyz), self._yaw0 + t * command[:, 2], gain)
        shift = p.base_height_m * g[:, :2] / np.maximum(-g[:, 2:3], 0.2)            # support_shift_m
        phase = np.mod(t[:, None] / p.period_s + TROT_PHASE, 1.0)                   # (B, 4)
        stance = phase < p.duty
        t_stance = p.duty * p.period_s
        yr = yaw_rate[:, None]
        hx, hy = 0.5 * t_stance * (cx - yr * self._ry), 0.5 * t_stance * (cy + yr * self._rx)  # half stride
        s_st = phase / p.duty
        s_sw = np.minimum(np.maximum((phase - p.duty) / (1.0 - p.duty), 0.0), 1.0)
        blend = 0.5 - 0.5 * np.cos(np.pi * s_sw)
        dv = v[:, :2] - command[:, :2]
        raibert = np.minimum(np.maximum(p.raibert_gain_s * dv, -p.raibert_max_m), p.raibert_max_m)
        tdx, tdy = hx + raibert[:, 0:1], hy + raibert[:, 1:2]                        # touchdown proposal
        if self._td is None:                                                         # first call: nominal stride
            self._td = (tdx, tdy)
        landing = stance & ~self._stance             # swing -> stance now: latch where the foot was sent
        sx, sy = np.where(landing, tdx, self._td[0]), np.where(landing, tdy, self._td[1])
        self._td, self._stance = (sx, sy), stance
        fb = t_stance * p.velocity_gain * np.minimum(np.maximum(-dv, -0.5), 0.5)
        sweep_x, sweep_y = 2.0 * hx + fb[:, 0:1], 2.0 * hy + fb[:, 1:2]
        st = stance
        ox = np.where(st, sx - sweep_x * s_st, (1.0 - blend) * (sx - sweep_x) + blend * tdx)
        oy = np.where(st, sy - sweep_y * s_st, (1.0 - blend) * (sy - sweep_y) + blend * tdy)
        lift = np.where(st, 0.0, p.step_height_m * np.sin(np.pi * s_sw) ** 2)
        feet = np.empty(stance.shape + (3,))
        feet[..., 0] = self._rx + ox + shift[:, 0:1]
        feet[..., 1] = self._ry + oy + self._width_y + shift[:, 1:2]
        # touchdown search: a scheduled stance foot that does not touch reaches down (the pair shares the load)
        feet[..., 2] = (-p.base_height_m + lift) - np.where(st & ~np.asarray(obs.foot_contact, bool), p.reach_m, 0.0)
        q, _ = self._ik(feet)
        share = st / np.maximum(st.sum(axis=1, keepdims=True), 1)
        force = (self.mass_kg * self.g_m_s2) * g_now[:, None, :] * share[..., None]
        q += joint_torques_nm(self.geo.chain, q, self.geo.foot_m, force) / self.kp_nm_rad
        return q.reshape(len(t), 12)

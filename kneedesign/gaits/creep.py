"""Creep: a statically stable walk, one leg in swing at a time, the CoM kept inside the support triangle.

The cycle (``period_s``) has four quarters, one per leg in the order LH, LF, RH, RF. Each quarter starts with a
body shift on all four feet (``shift_fraction`` of the quarter) that moves the CoM ``margin_m`` inside the
support triangle of the three legs that stay down (past the diagonal joining the swing leg's neighbours, from
its midpoint towards the opposite leg), then that leg swings. A full shift to the triangle's centroid (12 cm
fore-aft each quarter) threw the robot over by the sway's own acceleration. So the gravity line of the CoM falls inside the support when a foot leaves the ground, on flat ground
by construction (the shift is a cosine blend between the quarters' targets, from none at t = 0, so the CoM never leaves the
triangle of the leg swinging next while the previous foot lands). On a slope every foot also shifts downhill
by ``h tan(slope)`` (:func:`kneedesign.gaits.trot.support_shift_m`) so the support is centred under the CoM
along gravity. Stance feet move backwards at the commanded hip velocity all the cycle; each swing carries its
foot the stride forward. Foot targets are in the base frame for the level attitude; joint targets from the
closed-form IK; the weight feed-forward of the trot holds the load.
"""

from __future__ import annotations

import numpy as np

from kneedesign.gaits.kinematics import LegChain, inverse, shank_point_m
from kneedesign.gaits.params import CreepParams, load_gait
from kneedesign.gaits.trot import (WALK_KNEE_SIGN, GaitGeometry, first_order, gait_geometry, heading_yaw_rate,
                                   support_shift_m, weight_feedforward_rad, yaw_of)
from kneedesign.tolerances import ZERO_NORM

#: swing order LH, LF, RH, RF: the quarter of the cycle in which each leg (LF, RF, LH, RH) swings
CREEP_SLOT = np.array([1, 3, 0, 2])
#: each leg's neighbours (the legs neither it nor its diagonal opposite, 3 - leg)
NEIGHBOURS = np.array([[1, 2], [0, 3], [0, 3], [1, 2]])


def _blend(s: np.ndarray) -> np.ndarray:
    return 0.5 - 0.5 * np.cos(np.pi * np.clip(s, 0.0, 1.0))


def _min_jerk(s: np.ndarray) -> np.ndarray:
    """0 -> 1 with zero speed and acceleration at both ends: the body sway ends without an inertial kick when
    the swing starts (a cosine blend's end acceleration tilted the gravito-inertial vector by ~12 deg)."""
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10.0 - 15.0 * s + 6.0 * s ** 2)


def creep_foot_targets(p: CreepParams, geo: GaitGeometry, com_xy_m: np.ndarray, t_s: np.ndarray,
                       command: np.ndarray, yaw_rate: np.ndarray, gravity_shift_m: np.ndarray | None = None):
    """Foot targets (B, 4, 3) [m] in the base frame and the stance mask (B, 4).

    ``com_xy_m`` (2,) the CoM in the base frame at the stand; ``command`` (B, 3) (vx, vy, yaw rate), base frame;
    ``yaw_rate`` (B,) the rate to track; ``gravity_shift_m`` (B, 2) the slope's support shift.
    """
    B = len(t_s)
    q_share = 0.25
    w = (1.0 - p.shift_fraction) * q_share                         # swing share of the cycle
    u = np.mod(t_s / p.period_s, 1.0)                              # (B,) cycle phase
    psi = np.mod(u[:, None] - (CREEP_SLOT[None, :] + p.shift_fraction) * q_share, 1.0)     # (B, 4) leg phase
    stance = psi >= w
    r = geo.nominal_xy_m
    v_hip = np.stack([command[:, None, 0] - yaw_rate[:, None] * r[None, :, 1],
                      command[:, None, 1] + yaw_rate[:, None] * r[None, :, 0]], axis=-1)    # (B, 4, 2)
    stride = v_hip * p.period_s * (1.0 - w)
    s_st = (psi - w) / (1.0 - w)
    s_sw = psi / w
    offset = np.where(stance[..., None], stride * (0.5 - s_st[..., None]),
                      stride * (_blend(s_sw)[..., None] - 0.5))
    side = np.sign(r[:, 1])
    xy = r[None] + offset + np.stack([np.zeros(4), side * p.stance_width_m], axis=-1)[None]   # (B, 4, 2)

    # body shift: the CoM ``margin_m`` inside the diagonal joining the swing leg's neighbours, from that
    # diagonal's midpoint towards the opposite leg: the support triangle's long edge
    def shift_for(slot):                                           # slot (B,) -> (B, 2)
        leg = np.argmax(CREEP_SLOT[None, :] == slot[:, None], axis=1)
        b = np.arange(B)
        n1, n2 = NEIGHBOURS[leg, 0], NEIGHBOURS[leg, 1]
        p1, p2, p3 = xy[b, n1], xy[b, n2], xy[b, 3 - leg]
        e = (p2 - p1) / np.maximum(np.linalg.norm(p2 - p1, axis=1, keepdims=True), 1e-9)
        normal = np.stack([-e[:, 1], e[:, 0]], axis=1)
        normal *= np.sign(np.einsum("bi,bi->b", p3 - p1, normal))[:, None]
        return com_xy_m[None] - (0.5 * (p1 + p2) + p.margin_m * normal)

    slot_f = u / q_share
    slot = np.floor(slot_f).astype(int) % 4
    frac = slot_f - np.floor(slot_f)
    a = _min_jerk(frac / p.shift_fraction)[:, None]
    started = (t_s >= q_share * p.period_s)[:, None]           # the first shift starts from the stand
    shift = (1.0 - a) * np.where(started, shift_for((slot - 1) % 4), 0.0) + a * shift_for(slot)
    xy = xy + shift[:, None, :]
    if gravity_shift_m is not None:
        xy = xy + gravity_shift_m[:, None, :]
    lift = np.where(stance, 0.0, p.step_height_m * np.sin(np.pi * np.clip(s_sw, 0.0, 1.0)) ** 2)
    z = -p.base_height_m + lift
    return np.concatenate([xy, z[..., None]], axis=-1), stance


def static_shares(feet_xy_m: np.ndarray, stance: np.ndarray, com_xy_m: np.ndarray) -> np.ndarray:
    """(B, 4) the shares of the weight on the stance feet that hold the CoM statically (sum 1, moments balance):
    the least-norm solution of sum f = 1, sum f p = c over the stance feet, clipped at 0 and renormalised.
    Equal shares would make the legs push a lightly loaded foot as hard as the others and roll the robot
    onto the diagonal in every creep swing."""
    rel = feet_xy_m - com_xy_m[None, None, :]
    a = np.concatenate([np.ones_like(rel[..., :1]), rel], axis=-1) * stance[..., None]        # (B, 4, 3)
    rhs = np.array([1.0, 0.0, 0.0])
    gram = np.einsum("bli,blj->bij", a, a) + 1e-9 * np.eye(3)
    f = np.einsum("bli,bi->bl", a, np.linalg.solve(gram, np.broadcast_to(rhs, (len(a), 3))[..., None])[..., 0])
    f = np.clip(f, 0.0, None) * stance
    return f / np.maximum(f.sum(axis=1, keepdims=True), ZERO_NORM)


def stand_com_xy_m(model) -> np.ndarray:
    """(2,) the robot's CoM in the base frame at the model's keyframe [m]."""
    import mujoco
    d = mujoco.MjData(model)
    d.qpos[:] = model.key_qpos[0]
    mujoco.mj_forward(model, d)
    return (d.xmat[1].reshape(3, 3).T @ (d.subtree_com[1] - d.xpos[1]))[:2]


class CreepController:
    """The creep as a controller of the closed-loop engine (``control_hz``, ``reset(obs, cases)``, ``__call__``)."""

    def __init__(self, geo: GaitGeometry, params: CreepParams, com_xy_m: np.ndarray, mass_kg: float,
                 kp_nm_rad: float, control_hz: float = 50.0, gravity_m_s2: float = 9.81):
        self.geo, self.p, self.com_xy_m = geo, params, np.asarray(com_xy_m, float)
        self.mass_kg, self.kp_nm_rad, self.g_m_s2 = float(mass_kg), float(kp_nm_rad), float(gravity_m_s2)
        self.control_hz = float(control_hz)

    @classmethod
    def from_model(cls, model, params: CreepParams | None = None, control_hz: float = 50.0) -> "CreepController":
        geo = gait_geometry(LegChain.from_model(model), shank_point_m(model, "foot"))
        return cls(geo, params if params is not None else load_gait("creep"), stand_com_xy_m(model),
                   float(model.body_subtreemass[1]), float(model.actuator_gainprm[0, 0]), control_hz,
                   float(np.linalg.norm(model.opt.gravity)))

    def reset(self, obs, cases=None) -> None:
        self._t0 = np.asarray(obs.time_s, float).copy()
        self._yaw0 = yaw_of(obs.base_quat_wxyz)
        self._g = np.asarray(obs.projected_gravity_b, float).copy()
        self._q0 = np.asarray(obs.joint_pos_rad, float).reshape(-1, 4, 3).copy()

    def __call__(self, obs) -> np.ndarray:
        p = self.p
        t = np.asarray(obs.time_s, float) - self._t0
        command = np.array(obs.command, float)
        speed = np.linalg.norm(command[:, :2], axis=1, keepdims=True)
        command[:, :2] *= np.minimum(1.0, p.max_speed_m_s / np.maximum(speed, ZERO_NORM))
        g_now = np.asarray(obs.projected_gravity_b, float)
        self._g = first_order(self._g, g_now, 1.0 / self.control_hz, p.gravity_filter_s)
        yaw_rate = heading_yaw_rate(p, command, yaw_of(obs.base_quat_wxyz), self._yaw0 + t * command[:, 2])
        feet, stance = creep_foot_targets(p, self.geo, self.com_xy_m, t, command, yaw_rate,
                                          support_shift_m(p, self._g))
        q, _ = inverse(self.geo.chain, feet, self.geo.foot_m, WALK_KNEE_SIGN)
        # the weight feed-forward fades in over the first body shift (switched on at once it bounces the robot)
        share = static_shares(feet[..., :2], stance, self.com_xy_m) * \
            _blend(t / (0.25 * p.shift_fraction * p.period_s))[:, None]
        q = q + weight_feedforward_rad(self.geo, q, stance, g_now * self.g_m_s2, self.mass_kg, self.kp_nm_rad, share)
        # from the measured stand into the gait over the first body shift (a jump of the targets bounces it)
        a = _min_jerk(t / (0.25 * p.shift_fraction * p.period_s))[:, None, None]
        q = a * q + (1.0 - a) * self._q0
        return q.reshape(len(t), 12)

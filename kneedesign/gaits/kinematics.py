"""Closed-form leg kinematics of ANYmal C (and its knee variants), vectorised over any batch shape.

Each leg is the chain base -> HAA (about +x) -> HFE (about +y) -> KFE (about +y) -> a point fixed in the shank
frame (the foot centre, or the knee-wheel centre). Joint frames are aligned with the base at q = 0, as in the
lumped ANYmal C description; a knee build's shank frame may also be turned about the KFE axis by a constant
pitch (it keeps the stock foot offset), which commutes with the KFE turn and is folded into the point
(:func:`shank_point_m` gives it in KFE-aligned axes). So a leg is fully described by three offsets and the point:

    p_base = haa_origin + Rx(q_haa) [ hfe_offset + Ry(q_hfe) ( kfe_offset + Ry(q_kfe) point ) ]

with MuJoCo's right-handed joint rotations. Because HFE and KFE turn about the same axis, every y component after
the HAA stays constant (``hfe_offset_y + kfe_offset_y + point_y``), which makes the inverse exact:

- HAA: the one rotation about x that puts the target at that lateral offset, below the hip;
- KFE: the law of cosines in the sagittal plane, on the branch the caller names (``knee_sign``: the sign of
  ``q_kfe - psi``, where ``psi`` is the KFE angle at which the leg is longest; stand: front -1, hind +1);
- HFE: the angle between the planar vectors.

A point on the KFE axis (the wheel centre, with no radial offset) has two degrees of freedom: its KFE angle is
free and is taken from ``q_kfe``. Arrays: angles ``(..., 4, 3)`` [rad] in (HAA, HFE, KFE) order per leg, positions
``(..., 4, 3)`` [m] in the base frame, legs in :data:`LEGS` order. No Python loop over robots.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from kneedesign.names import LEGS
from kneedesign.tolerances import DIVIDE_GUARD, ON_AXIS_TOL_M, QUAT_ALIGNED



@dataclass(frozen=True)
class LegChain:
    """Offsets of the four legs [m], shape (4, 3) each, legs in LEGS order."""

    haa_origin_m: np.ndarray   # HAA joint origin in the base frame
    hfe_offset_m: np.ndarray   # HFE joint origin in the HAA (hip) frame
    kfe_offset_m: np.ndarray   # KFE joint origin in the HFE (thigh) frame

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> "LegChain":
        """Read the chain from a compiled model whose leg bodies are ``<LEG>_HIP``, ``_THIGH``, ``_SHANK``."""
        rows = []
        for body in ("HIP", "THIGH", "SHANK"):
            ids = [_id(model, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_{body}") for leg in LEGS]
            quat = model.body_quat[ids]
            # the shank may be turned about the KFE axis (y): that turn is folded into shank_point_m
            aligned = np.abs(quat[:, [1, 3]]).max() < QUAT_ALIGNED if body == "SHANK" else \
                np.allclose(quat, [1.0, 0.0, 0.0, 0.0], atol=QUAT_ALIGNED)
            if not aligned:
                raise ValueError(f"leg bodies *_{body} are not aligned with the base; the closed form needs them aligned")
            rows.append(np.array(model.body_pos[ids], dtype=float))
        for joint, axis in (("HAA", (1, 0, 0)), ("HFE", (0, 1, 0)), ("KFE", (0, 1, 0))):
            ids = [_id(model, mujoco.mjtObj.mjOBJ_JOINT, f"{leg}_{joint}") for leg in LEGS]
            if not np.allclose(model.jnt_axis[ids], axis) or np.any(model.jnt_pos[ids] != 0):
                raise ValueError(f"joints *_{joint} must turn about {axis} through their body origin")
        return cls(*rows)


def _id(model, kind, name: str) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        raise ValueError(f"model has no {kind.name[6:].lower()} named {name!r}")
    return i


def shank_point_m(model: mujoco.MjModel, site_suffix: str) -> np.ndarray:
    """(4, 3) position [m] of the sites ``<LEG>_<site_suffix>`` relative to their leg's KFE, in the shank frame
    turned back by its constant pitch about the KFE axis (= the shank frame of an aligned model; at any q)."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    out = np.empty((4, 3))
    pitch = np.empty(9)
    for k, leg in enumerate(LEGS):
        shank = _id(model, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_SHANK")
        site = _id(model, mujoco.mjtObj.mjOBJ_SITE, f"{leg}_{site_suffix}")
        rot = data.xmat[shank].reshape(3, 3)
        mujoco.mju_quat2Mat(pitch, model.body_quat[shank])
        out[k] = pitch.reshape(3, 3) @ rot.T @ (data.site_xpos[site] - data.xpos[shank])
    return out


def _rot_x(v: np.ndarray, q: np.ndarray) -> np.ndarray:
    c, s = np.cos(q), np.sin(q)
    v0, v1, v2 = v[..., 0], v[..., 1], v[..., 2]
    out = np.empty(np.broadcast_shapes(v0.shape, c.shape) + (3,))
    out[..., 0] = v0
    out[..., 1] = c * v1 - s * v2
    out[..., 2] = s * v1 + c * v2
    return out


def _rot_y(v: np.ndarray, q: np.ndarray) -> np.ndarray:
    c, s = np.cos(q), np.sin(q)
    v0, v1, v2 = v[..., 0], v[..., 1], v[..., 2]
    out = np.empty(np.broadcast_shapes(v0.shape, c.shape) + (3,))
    out[..., 0] = c * v0 + s * v2
    out[..., 1] = v1
    out[..., 2] = -s * v0 + c * v2
    return out


def forward(chain: LegChain, q: np.ndarray, point_m: np.ndarray) -> np.ndarray:
    """Positions [m] in the base frame of ``point_m`` (4, 3) in the shank frames at joint angles q (..., 4, 3)."""
    q = np.asarray(q, dtype=float)
    v = chain.kfe_offset_m + _rot_y(np.broadcast_to(point_m, q.shape), q[..., 2])
    v = chain.hfe_offset_m + _rot_y(v, q[..., 1])
    return chain.haa_origin_m + _rot_x(v, q[..., 0])


def fast_clip(x, lo, hi):
    """``np.clip(x, lo, hi)`` to the bit (NaN kept), as two ufuncs: np.clip's Python-level dispatch costs ~5 us a
    call, and the gaits clip small (B, 4) arrays several times every control period."""
    return np.minimum(np.maximum(x, lo), hi)


def _wrap(a: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(a), np.cos(a))


def inverse(chain: LegChain, p_m: np.ndarray, point_m: np.ndarray, knee_sign: np.ndarray,
            q_kfe: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles (..., 4, 3) [rad] that put ``point_m`` at base-frame targets ``p_m`` (..., 4, 3).

    ``knee_sign`` (4,) or (..., 4) picks the knee branch (+1 or -1, see the module docstring). For a point on
    the KFE axis the KFE angle is not determined by the target: ``q_kfe`` is returned for it. Returns the angles
    and a boolean mask (..., 4) of targets that were reachable; unreachable ones are clipped to the nearest
    reachable configuration along the same directions (leg fully stretched or folded).
    """
    p = np.asarray(p_m, dtype=float)
    point = np.broadcast_to(np.asarray(point_m, dtype=float), p.shape)
    v = p - chain.haa_origin_m
    lateral = chain.hfe_offset_m[..., 1] + chain.kfe_offset_m[..., 1] + point[..., 1]
    r = np.hypot(v[..., 1], v[..., 2])
    reach_haa = r >= np.abs(lateral)
    q_haa = _wrap(np.arctan2(v[..., 2], v[..., 1]) + np.arccos(np.clip(lateral / np.maximum(r, DIVIDE_GUARD), -1, 1)))
    # the target in the hip frame (HAA undone), then relative to the HFE origin, in the sagittal (x, z) plane
    c0, s0 = np.cos(-q_haa), np.sin(-q_haa)  # only the x and z of Rx(-q_haa) v are needed
    wx, wz = v[..., 0] - chain.hfe_offset_m[..., 0], (s0 * v[..., 1] + c0 * v[..., 2]) - chain.hfe_offset_m[..., 2]
    tx, tz = chain.kfe_offset_m[..., 0], chain.kfe_offset_m[..., 2]
    sx, sz = point[..., 0], point[..., 2]
    a, b = tx * sx + tz * sz, tx * sz - tz * sx
    lever = np.hypot(a, b)
    on_axis = np.hypot(sx, sz) < ON_AXIS_TOL_M
    cos_term = 0.5 * (wx * wx + wz * wz - tx * tx - tz * tz - sx * sx - sz * sz) / np.where(on_axis, 1.0, lever)
    reach_kfe = on_axis | (np.abs(cos_term) <= 1.0)
    q_k = np.arctan2(b, a) + np.asarray(knee_sign) * np.arccos(np.clip(cos_term, -1.0, 1.0))
    q_k = _wrap(np.where(on_axis, np.broadcast_to(q_kfe, q_k.shape), q_k))
    # the thigh-frame vector to the point at that knee angle, and the HFE angle that turns it onto the target
    c, s = np.cos(q_k), np.sin(q_k)
    ux, uz = tx + c * sx + s * sz, tz - s * sx + c * sz
    q_hfe = _wrap(np.arctan2(uz, ux) - np.arctan2(wz, wx))
    return np.stack([q_haa, q_hfe, q_k], axis=-1), reach_haa & reach_kfe


class FixedPointIK:
    """:func:`inverse` for one fixed point per leg ((4, 3) in the shank frames) and fixed knee branches (4,):
    the terms that depend only on the chain and the point are computed once, and only the angles and the
    reachable mask come back. Same method (and values to rounding) as :func:`inverse`; for a controller that
    solves the same legs every control period. Points on the KFE axis are not supported (use :func:`inverse`)."""

    def __init__(self, chain: LegChain, point_m: np.ndarray, knee_sign: np.ndarray):
        point = np.asarray(point_m, dtype=float).reshape(4, 3)
        if np.any(np.hypot(point[:, 0], point[:, 2]) < ON_AXIS_TOL_M):
            raise ValueError("FixedPointIK: a point lies on the KFE axis; use inverse() with q_kfe")
        self.origin = chain.haa_origin_m
        self.lateral = chain.hfe_offset_m[:, 1] + chain.kfe_offset_m[:, 1] + point[:, 1]
        self.abs_lateral = np.abs(self.lateral)
        self.hfe_x, self.hfe_z = chain.hfe_offset_m[:, 0], chain.hfe_offset_m[:, 2]
        tx, tz = chain.kfe_offset_m[:, 0], chain.kfe_offset_m[:, 2]
        sx, sz = point[:, 0], point[:, 2]
        a, b = tx * sx + tz * sz, tx * sz - tz * sx
        self.lever = np.hypot(a, b)
        self.squares = tx * tx + tz * tz + sx * sx + sz * sz
        self.knee_base = np.arctan2(b, a)
        self.knee_sign = np.broadcast_to(np.asarray(knee_sign, dtype=float), (4,)).copy()
        self.tx, self.tz, self.sx, self.sz = tx, tz, sx, sz

    def __call__(self, p_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(angles (..., 4, 3) [rad], reachable (..., 4)) for base-frame targets ``p_m`` (..., 4, 3)."""
        p = np.asarray(p_m, dtype=float)
        vx, vy, vz = p[..., 0] - self.origin[:, 0], p[..., 1] - self.origin[:, 1], p[..., 2] - self.origin[:, 2]
        r = np.hypot(vy, vz)
        q_haa = _wrap(np.arctan2(vz, vy) + np.arccos(fast_clip(self.lateral / np.maximum(r, DIVIDE_GUARD), -1.0, 1.0)))
        c0, s0 = np.cos(-q_haa), np.sin(-q_haa)
        wx, wz = vx - self.hfe_x, (s0 * vy + c0 * vz) - self.hfe_z
        cos_term = 0.5 * (wx * wx + wz * wz - self.squares) / self.lever
        ok = (r >= self.abs_lateral) & (np.abs(cos_term) <= 1.0)
        q_k = _wrap(self.knee_base + self.knee_sign * np.arccos(fast_clip(cos_term, -1.0, 1.0)))
        c, s = np.cos(q_k), np.sin(q_k)
        ux, uz = self.tx + c * self.sx + s * self.sz, self.tz - s * self.sx + c * self.sz
        out = np.empty(q_haa.shape + (3,))
        out[..., 0] = q_haa
        out[..., 1] = _wrap(np.arctan2(uz, ux) - np.arctan2(wz, wx))
        out[..., 2] = q_k
        return out, ok


def _arms(chain: LegChain, q: np.ndarray, point_m: np.ndarray):
    """The lever arms of the three joints and their cos/sin: what :func:`jacobian` and
    :func:`joint_torques_nm` share (component arrays of shape (..., 4))."""
    q = np.asarray(q, dtype=float)
    point = np.asarray(point_m, dtype=float)  # (4, 3) or (..., 4, 3): broadcasts against q's (..., 4)
    c0, s0 = np.cos(q[..., 0]), np.sin(q[..., 0])
    c1, s1 = np.cos(q[..., 1]), np.sin(q[..., 1])
    c2, s2 = np.cos(q[..., 2]), np.sin(q[..., 2])
    # KFE -> point in the thigh frame (Ry(q_kfe) point), HFE -> point before HFE turns, HAA -> point before HAA turns
    kx, kz = c2 * point[..., 0] + s2 * point[..., 2], -s2 * point[..., 0] + c2 * point[..., 2]
    ax, az = chain.kfe_offset_m[..., 0] + kx, chain.kfe_offset_m[..., 2] + kz
    ly = chain.hfe_offset_m[..., 1] + (chain.kfe_offset_m[..., 1] + point[..., 1])
    lz = chain.hfe_offset_m[..., 2] + (-s1 * ax + c1 * az)
    return c0, s0, c1, s1, kx, kz, ax, az, ly, lz


def _columns(c0, s0, c1, s1, kx, kz, ax, az, ly, lz):
    """The Jacobian's columns as components: HAA (0, y, z); HFE and KFE (x, y, z)."""
    # HAA: Rx(q_haa) (ex x leg) = Rx (0, -lz, ly); HFE / KFE: Rx(q_haa) Ry(q_hfe) (ey x arm), ey x (x, ., z) = (z, 0, -x)
    h = (c0 * -lz - s0 * ly, s0 * -lz + c0 * ly)
    cols = []
    for x, z in ((az, -ax), (kz, -kx)):
        rx, rz = c1 * x + s1 * z, -s1 * x + c1 * z
        cols.append((rx, -s0 * rz, c0 * rz))
    return h, cols[0], cols[1]


def jacobian(chain: LegChain, q: np.ndarray, point_m: np.ndarray) -> np.ndarray:
    """(..., 4, 3, 3) d position / d (q_haa, q_hfe, q_kfe) of ``point_m`` in the base frame [m/rad], analytic."""
    (h1, h2), hfe, kfe = _columns(*_arms(chain, q, point_m))
    out = np.empty(np.shape(h1) + (3, 3))
    out[..., 0, 0] = 0.0
    out[..., 1, 0], out[..., 2, 0] = h1, h2
    for j, col in ((1, hfe), (2, kfe)):
        for i in range(3):
            out[..., i, j] = col[i]
    return out


def joint_torques_nm(chain: LegChain, q: np.ndarray, point_m: np.ndarray, force_n: np.ndarray) -> np.ndarray:
    """(..., 4, 3) joint torques [N m] that balance a force ``force_n`` (..., 4, 3) [N] (base frame) applied at
    ``point_m``: ``J^T F`` (:func:`jacobian`), without forming J."""
    f = np.asarray(force_n, dtype=float)
    (h1, h2), hfe, kfe = _columns(*_arms(chain, q, point_m))
    fx, fy, fz = f[..., 0], f[..., 1], f[..., 2]
    tau_haa = h1 * fy + h2 * fz
    out = np.empty(tau_haa.shape + (3,))
    out[..., 0] = tau_haa
    out[..., 1] = hfe[0] * fx + hfe[1] * fy + hfe[2] * fz
    out[..., 2] = kfe[0] * fx + kfe[1] * fy + kfe[2] * fz
    return out


def longest_kfe_rad(chain: LegChain, point_m: np.ndarray) -> np.ndarray:
    """(4,) KFE angle [rad] at which the leg is longest (``psi``); knee branches bend either side of it."""
    tx, tz = chain.kfe_offset_m[..., 0], chain.kfe_offset_m[..., 2]
    sx, sz = point_m[..., 0], point_m[..., 2]
    return np.arctan2(tx * sz - tz * sx, tx * sx + tz * sz)

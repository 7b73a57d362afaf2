"""From joint loads to part loads: leg kinematics, Jacobians, F = -J^-T tau, contact forces in the part frame.

Frames: base (x forward, y left, z up); shank frame of each leg (origin on the KFE axis at the drive
output face; axes parallel to base at q = 0 on the stock robot, turned about the KFE axis by the shin pitch
with the knee, see `kneedesign.geometry.layout`); the *part frame* is the left-leg shank frame the knee parts
are built in. Right legs carry the same parts turned 180 deg about z, so their shank-frame vectors map into
the part frame by Rz(pi): (x, y, z) -> (-x, -y, z).

Statics: with motor torques tau balancing a ground force F_c on the contact point p of a leg in stance,
tau + J(q)^T F_c = 0, where J = dp/dq (base frame). So F_c = -J^-T tau: the issue's F = J^-T tau is the
force the foot applies to the ground, F_c its reaction on the robot. Leg gravity and inertia are neglected
(under 7 kg per leg against contact forces of several hundred N). Where the log carries contact forces
they are used instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from ..tolerances import DIVIDE_GUARD
from .logs import LEGS, LoadLog

#: samples whose leg Jacobian condition number exceeds this are not inverted (leg stretched straight)
MAX_JACOBIAN_CONDITION = 200.0
#: mirror of right-leg shank-frame vectors into the part frame
RZ_PI = np.diag([-1.0, -1.0, 1.0])


def _rotation(axis: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Rodrigues rotations (T, 3, 3) about a fixed unit axis by angles q (T,)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    s, c = np.sin(q)[:, None, None], np.cos(q)[:, None, None]
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def quat_to_matrix(q_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrices (T, 3, 3) from unit quaternions (T, 4) w, x, y, z."""
    q = np.asarray(q_wxyz, float)
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], -2)


@dataclass(frozen=True, eq=False)
class LegKinematics:
    """Kinematic chain base -> hip -> thigh -> shank of one leg, and its contact geometry.

    Attributes:
        leg: LF, RF, LH or RH.
        T_parent: (3, 4, 4) joint origins of HAA, HFE, KFE in their parent link frames (q = 0).
        axes: (3, 3) joint axes in the child frames.
        foot_center_m: foot-sphere centre, shank frame [m].
        foot_radius_m: foot-sphere radius [m].
        wheel_center_m: knee-wheel centre, shank frame [m] (None without the knee modification).
        wheel_radius_m: knee-wheel tread radius [m].
    """

    leg: str
    T_parent: np.ndarray
    axes: np.ndarray
    foot_center_m: np.ndarray
    foot_radius_m: float
    wheel_center_m: np.ndarray | None = None
    wheel_radius_m: float | None = None

    @property
    def mirrored(self) -> bool:
        return self.leg.startswith("R")

    def to_part(self, v: np.ndarray) -> np.ndarray:
        """Shank-frame vectors or points (..., 3) of this leg in the part frame."""
        return v @ RZ_PI.T if self.mirrored else v

    def from_part(self, v: np.ndarray) -> np.ndarray:
        return self.to_part(v)  # Rz(pi) is its own inverse

    def chain(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Vectorised forward kinematics.

        Args:
            q: (T, 3) joint angles HAA, HFE, KFE [rad].

        Returns:
            R_base_shank (T, 3, 3), p_base_shank (T, 3) [m], joint origins (T, 3, 3) [m] and joint axes
            (T, 3, 3) in the base frame (index 1 = joint).
        """
        q = np.atleast_2d(np.asarray(q, float))
        n = len(q)
        R = np.broadcast_to(np.eye(3), (n, 3, 3))
        p = np.zeros((n, 3))
        origins, axes = [], []
        for j in range(3):
            Tp = self.T_parent[j]
            p = p + R @ Tp[:3, 3]
            R = R @ Tp[:3, :3]
            origins.append(p)
            axes.append(R @ self.axes[j])
            R = R @ _rotation(self.axes[j], q[:, j])
        return R, p, np.stack(origins, 1), np.stack(axes, 1)

    def jacobian(self, q: np.ndarray, point_shank_m: np.ndarray) -> np.ndarray:
        """Position Jacobians (T, 3, 3) [m/rad] of a shank-frame point (3,) or (T, 3) in the base frame."""
        R, p, o, a = self.chain(q)
        x = p + np.einsum("tij,tj->ti", R, np.broadcast_to(point_shank_m, p.shape))
        return np.cross(a, x[:, None, :] - o, axis=2).transpose(0, 2, 1)


def leg_kinematics(model, wheel_radius_m: float | None = None) -> dict[str, LegKinematics]:
    """Chains of the four legs from a `kneedesign.describe.model.RobotModel` (the design's URDF)."""
    out = {}
    for leg in LEGS:
        js = [model.joints[f"{leg}_{j}"] for j in ("HAA", "HFE", "KFE")]
        foot = [g for g in model.links[f"{leg}_FOOT"].collisions if g.kind == "sphere"]
        if not foot:
            raise ParameterError(f"URDF link {leg}_FOOT has no collision sphere")
        T_foot = model.joints[f"{leg}_FOOT_FIXED"].T_parent @ foot[0].T_link
        wheel_joint = model.joints.get(f"{leg}_KNEE_WHEEL_FIXED")
        out[leg] = LegKinematics(
            leg=leg,
            T_parent=np.stack([j.T_parent for j in js]),
            axes=np.stack([np.asarray(j.axis, float) for j in js]),
            foot_center_m=T_foot[:3, 3].copy(),
            foot_radius_m=float(foot[0].size[0]),
            wheel_center_m=None if wheel_joint is None else wheel_joint.T_parent[:3, 3].copy(),
            wheel_radius_m=wheel_radius_m if wheel_joint is not None else None,
        )
    return out


def contact_force_from_torque(kin: LegKinematics, q: np.ndarray, tau_Nm: np.ndarray,
                              point_shank_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ground force on the contact point from the joint torques, F_c = -J^-T tau (base frame).

    Args:
        q, tau_Nm: (T, 3) joint angles [rad] and torques [N m] of HAA, HFE, KFE.
        point_shank_m: (3,) or (T, 3) contact point in the shank frame [m].

    Returns:
        force (T, 3) [N], base frame, zero where the leg is too close to a singular configuration;
        valid (T,) bool.
    """
    J = kin.jacobian(q, point_shank_m)
    cond = np.linalg.cond(J)
    valid = np.isfinite(cond) & (cond < MAX_JACOBIAN_CONDITION)
    F = np.zeros((len(J), 3))
    if valid.any():
        F[valid] = -np.linalg.solve(J[valid].transpose(0, 2, 1), np.asarray(tau_Nm, float)[valid][..., None])[..., 0]
    return F, valid


def torque_from_contact_force(kin: LegKinematics, q: np.ndarray, force_base_N: np.ndarray,
                              point_shank_m: np.ndarray) -> np.ndarray:
    """Joint torques (T, 3) [N m] that hold a ground force (T, 3) on a contact point: tau = -J^T F_c."""
    J = kin.jacobian(q, point_shank_m)
    return -np.einsum("tji,tj->ti", J, np.asarray(force_base_N, float))


@dataclass(frozen=True, eq=False)
class PartLoads:
    """Contact loads of every sample and leg, in the part frame (left-leg shank frame).

    Attributes:
        time_s: (T,) [s].
        knee_force_N, foot_force_N: (T, 4, 3) ground forces on the knee wheel and the foot [N].
        knee_point_m, foot_point_m: (T, 4, 3) where they act [m].
        kfe_torque_Nm: (T, 4) recorded KFE torque [N m].
        valid: (T, 4) False where the loads could not be recovered (singular leg Jacobian).
        source: "contact forces" or "joint torques".
    """

    time_s: np.ndarray
    knee_force_N: np.ndarray
    foot_force_N: np.ndarray
    knee_point_m: np.ndarray
    foot_point_m: np.ndarray
    kfe_torque_Nm: np.ndarray
    valid: np.ndarray
    source: str


def _unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-9, v / np.maximum(n, DIVIDE_GUARD), fallback)


def contact_points(kin: LegKinematics, force_shank: np.ndarray, down_shank: np.ndarray, what: str) -> np.ndarray:
    """Contact points (T, 3) in the shank frame: where a force pushing on the foot sphere / wheel tread acts.

    The contact sits opposite the force direction from the sphere centre (foot) or, in the wheel plane,
    from the wheel centre (knee); with no force, straight below (`down_shank`, (T, 3) unit).
    """
    if what == "foot":
        return kin.foot_center_m - kin.foot_radius_m * _unit(force_shank, -down_shank)
    axis = np.array([0.0, 1.0, 0.0])  # the axle is along y in both left and right shank frames
    f = force_shank - (force_shank @ axis)[:, None] * axis
    d = down_shank - (down_shank @ axis)[:, None] * axis
    return kin.wheel_center_m - kin.wheel_radius_m * _unit(f, -_unit(d, np.array([0.0, 0.0, -1.0])))


def part_loads(log: LoadLog, kins: dict[str, LegKinematics]) -> PartLoads:
    """Contact forces and points of every sample and leg in the part frame.

    With recorded contact forces (world frame) they are rotated into each shank frame through the base
    orientation (level if the log has none). Without them, every leg is taken to stand on its foot and
    F_c = -J^-T tau; the knee force is then zero (torques alone cannot split a load between two contacts).
    """
    T = log.n_samples
    R_wb = quat_to_matrix(log.base_quat_wxyz) if log.base_quat_wxyz is not None else np.broadcast_to(np.eye(3), (T, 3, 3))
    down_world = np.array([0.0, 0.0, -1.0])
    out = {k: np.zeros((T, 4, 3)) for k in ("kf", "ff", "kp", "fp")}
    valid = np.ones((T, 4), bool)
    source = "contact forces" if (log.knee_force_N is not None or log.foot_force_N is not None) else "joint torques"
    for i, leg in enumerate(LEGS):
        kin = kins[leg]
        q = log.pos_rad[:, i, :]
        R_bs, _, _, _ = kin.chain(q)
        R_ws = R_wb @ R_bs                                   # world <- shank
        down = np.einsum("tji,j->ti", R_ws, down_world)      # world down in the shank frame
        if source == "contact forces":
            for key, arr in (("kf", log.knee_force_N), ("ff", log.foot_force_N)):
                if arr is not None:
                    out[key][:, i] = np.einsum("tji,tj->ti", R_ws, arr[:, i])
        else:
            p0 = kin.foot_center_m - kin.foot_radius_m * down  # contact point below the sphere centre
            F_base, ok = contact_force_from_torque(kin, q, log.tau_Nm[:, i, :], p0)
            out["ff"][:, i] = np.einsum("tji,tj->ti", R_bs, F_base)
            valid[:, i] = ok
        fp = contact_points(kin, out["ff"][:, i], down, "foot")
        kp = contact_points(kin, out["kf"][:, i], down, "knee") if kin.wheel_center_m is not None else fp * 0
        out["ff"][:, i] = kin.to_part(out["ff"][:, i])
        out["kf"][:, i] = kin.to_part(out["kf"][:, i])
        out["fp"][:, i] = kin.to_part(fp)
        out["kp"][:, i] = kin.to_part(kp)
    return PartLoads(log.time_s, out["kf"], out["ff"], out["kp"], out["fp"], log.tau_Nm[:, :, 2].copy(), valid, source)

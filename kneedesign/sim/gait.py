"""Gait metrics of one case from its sampled time series (issue 14, section 5; vectorised numpy).

Every function takes arrays over the K samples of a case and the boolean ``scored`` mask (t >=
settle_s, and up to a tilt-table failure). Definitions are those of the metric registry
(:mod:`kneedesign.metrics`); a value that cannot be computed is NaN.
"""

from __future__ import annotations

import math

import numpy as np

from kneedesign.names import LEGS
from kneedesign.tolerances import FLOOR_GUARD, TIME_EDGE_S

WINDOW_S = 1.0
"""GIIM averaging window of the paper's Fig. 7 statistic."""
TESTBED_WINDOW_S = 2.7
"""Window of the testbed's minimum-GIIM statistic (the paper's Fig. 11: minimum GIIM over 2.7 s windows)."""
SWITCH_WINDOW_S = 0.1
"""Half-width of the window around a contact switch in which the GIIM dip is measured."""
MIN_SPEED_FOR_COT_M_S = 0.01
"""Below this mean planar CoM speed the cost of transport is undefined (NaN)."""


def _windows(t: np.ndarray, window_s: float) -> tuple[np.ndarray, int]:
    """(window index of each sample, number of complete windows of ``window_s`` from t[0])."""
    if len(t) < 2:
        return np.zeros(len(t), int), 0
    dt = float(np.median(np.diff(t)))
    w = np.floor((t - t[0]) / window_s + FLOOR_GUARD).astype(int)
    return w, int(np.floor((t[-1] - t[0] + dt) / window_s + FLOOR_GUARD))


def windowed_mean(t: np.ndarray, x: np.ndarray, window_s: float = WINDOW_S) -> float:
    """Mean over the complete windows of ``window_s`` (from t[0]) of each window's mean of ``x``."""
    w, n_complete = _windows(t, window_s)
    if n_complete < 1:
        return math.nan
    keep = w < n_complete
    sums = np.bincount(w[keep], weights=x[keep], minlength=n_complete)
    counts = np.bincount(w[keep], minlength=n_complete)
    return float(np.mean(sums / counts))


def windowed_min(t: np.ndarray, x: np.ndarray, window_s: float = TESTBED_WINDOW_S) -> float:
    """Mean over the complete windows of ``window_s`` (from t[0]) of each window's minimum of ``x``."""
    w, n_complete = _windows(t, window_s)
    if n_complete < 1:
        return math.nan
    keep = w < n_complete
    mins = np.full(n_complete, np.inf)
    np.minimum.at(mins, w[keep], x[keep])
    return float(np.mean(mins))


def contact_switches(flags: np.ndarray) -> np.ndarray:
    """(K,) bool: a contact flag ((K, n) bool) changed since the previous sample (False at 0)."""
    out = np.zeros(len(flags), bool)
    out[1:] = np.any(flags[1:] != flags[:-1], axis=1)
    return out


def switch_dip(t: np.ndarray, giim: np.ndarray, switch: np.ndarray, half_s: float = SWITCH_WINDOW_S) -> float:
    """Mean over switches of (mean GIIM in [t_s - half, t_s)) - (min GIIM in [t_s - half, t_s + half])."""
    ts = t[np.flatnonzero(switch)]
    # t ascends, so each window is a slice: [lo, k) before the switch, [lo, hi) around it (the same samples,
    # in the same order, as the masks t >= t_s - half and t < t_s, t <= t_s + half)
    lo = np.searchsorted(t, ts - half_s - TIME_EDGE_S, side="left")
    at = np.searchsorted(t, ts, side="left")
    hi = np.searchsorted(t, ts + half_s + TIME_EDGE_S, side="right")
    some = at > lo
    if not some.any():
        return math.nan
    lo, at, hi = lo[some], at[some], hi[some]
    # every window at once, padded to the widest: (switches, width) sample indices; the padding adds 0.0 to a
    # window's sum, after its samples (the slice's sum to the bit while windows are under 8 samples, as 0.1 s
    # at 50 Hz; to rounding beyond, where numpy sums a slice pairwise), and inf to its minimum. 170 switches
    # of a 4 s trot took 2.8 ms as a loop over slices.
    idx = lo[:, None] + np.arange(int((hi - lo).max()))
    vals = giim[np.minimum(idx, len(giim) - 1)]
    w = int((at - lo).max())
    before = np.where(idx[:, :w] < at[:, None], vals[:, :w], 0.0).sum(axis=1) / (at - lo)
    low = np.where(idx < hi[:, None], vals, np.inf).min(axis=1)
    return float(np.mean(before - low))


def rms(x: np.ndarray) -> float:
    """Root mean square over the rows of ``x`` ((K,) or (K, n): norm over the last axis)."""
    x = np.asarray(x, float)
    if x.size == 0:
        return math.nan
    sq = x * x if x.ndim == 1 else (x * x).sum(axis=-1)
    return float(np.sqrt(sq.mean()))


def contact_slip(dt_s: float, touching: np.ndarray, point_vel: np.ndarray, normal: np.ndarray) -> float:
    """Largest over the bodies of the distance slid while touching [m].

    Args:
        dt_s: sample spacing [s].
        touching: (K, n) bool.
        point_vel: (K, n, 3) velocity of each body's material point at its contact centroid (world).
        normal: ground normal (3,) or (K, n, 3).
    """
    vn = (point_vel * normal).sum(axis=-1, keepdims=True)
    vt = np.linalg.norm(point_vel - vn * normal, axis=-1)
    slid = np.where(touching & np.isfinite(vt), vt, 0.0).sum(axis=0) * dt_s
    return float(slid.max()) if slid.size else math.nan


def gait_values(t: np.ndarray, scored: np.ndarray, giim: np.ndarray, com_m: np.ndarray, uphill: np.ndarray,
                lin_vel_b: np.ndarray, yaw_rate_b: np.ndarray, command: np.ndarray, foot: np.ndarray | None,
                knee: np.ndarray | None, point_vel: np.ndarray | None, normal: np.ndarray,
                knee_force_n: np.ndarray | None, joint_torque_nm: np.ndarray | None,
                joint_vel_rad_s: np.ndarray | None, torque_limit_nm: np.ndarray | None, weight_n: float) -> dict:
    """The registry's gait metrics of one case (see :mod:`kneedesign.metrics` for their definitions).

    Args:
        t, scored, giim: (K,) sample times [s], scored mask, GIIM [rad].
        com_m: (K, 3) whole-body CoM (world).
        uphill: (3,) unit climb direction (world).
        lin_vel_b: (K, 3) base velocity in the base frame; yaw_rate_b: (K,) base z angular rate [rad/s].
        command: (K, 3) command (vx, vy, yaw rate), base frame.
        foot, knee: (K, 4) bool contact flags, or None without the per-limb sensors.
        point_vel: (K, 8, 3) contact-point material velocities (feet then knees), or None.
        normal: ground normal (3,) or (K, 8, 3).
        knee_force_n: (K, 4) knee normal forces [N], or None.
        joint_torque_nm, joint_vel_rad_s: (K, J) actuator torques and joint rates, or None.
        torque_limit_nm: (J,) actuator torque limits (inf when unlimited).
        weight_n: robot weight m g [N].
    """
    s = np.asarray(scored, bool)
    out: dict = {}
    ts = t[s]
    if len(ts) == 0:
        return out
    span = float(ts[-1] - ts[0])
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    out["giim_mean_per_s"] = windowed_mean(ts, giim[s])
    out["giim_window_min_rad"] = windowed_min(ts, giim[s])
    err = lin_vel_b[s, :2] - command[s, :2]
    out["cmd_lin_err_m_s"] = rms(err)
    out["cmd_yaw_err_rad_s"] = rms(yaw_rate_b[s] - command[s, 2])
    com = com_m[s]
    out["progress_uphill_m"] = float((com[-1] - com[0]) @ uphill)
    out["progress_m_s"] = out["progress_uphill_m"] / span if span > 0 else math.nan
    if foot is not None and knee is not None:
        flags = np.concatenate([foot, knee], axis=1)[s]
        for i, leg in enumerate(LEGS):
            out[f"contact_frac_{leg}_foot"] = float(flags[:, i].mean())
            out[f"contact_frac_{leg}_knee"] = float(flags[:, 4 + i].mean())
        sw = contact_switches(flags)
        changes = int(np.count_nonzero(flags[1:] != flags[:-1]))
        out["switches_per_s"] = changes / span if span > 0 else math.nan
        out["giim_switch_dip_rad"] = switch_dip(ts, giim[s], sw)
        if point_vel is not None:
            nrm = normal if np.ndim(normal) == 1 else normal[s]
            out["slip_m"] = contact_slip(dt, flags, point_vel[s], nrm)
    if knee_force_n is not None:
        kf = knee_force_n[s]
        out["peak_knee_force_n"] = float(np.nanmax(kf, initial=0.0)) if np.isfinite(kf).any() else math.nan
    if joint_torque_nm is not None and joint_vel_rad_s is not None and joint_torque_nm.shape[1] > 0:
        tau, qd = joint_torque_nm[s], joint_vel_rad_s[s]
        power = np.abs(tau * qd).sum(axis=1).mean()
        planar = com[-1] - com[0]
        v = float(np.linalg.norm(planar - (planar @ _vertical(normal)) * _vertical(normal))) / span if span > 0 else 0.0
        out["cost_of_transport"] = float(power / (weight_n * v)) if v >= MIN_SPEED_FOR_COT_M_S else math.nan
        limit = np.asarray(torque_limit_nm, float)
        out["torque_sat_frac"] = float(np.any(np.abs(tau) >= limit * (1.0 - 1e-9), axis=1).mean())
    return out


def _vertical(normal: np.ndarray) -> np.ndarray:
    n = np.asarray(normal, float)
    return n if n.ndim == 1 else np.array([0.0, 0.0, 1.0])

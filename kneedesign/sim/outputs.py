"""Files of one simulated case: ``metrics.json`` and ``trace.npz`` (``kneedesign simulate --out DIR``).

``trace.npz`` holds the case's samples (K rows at ``--sample-hz`` from t = 0; ``settle_s`` is in
metrics.json's case), SI units:

| key | shape | content |
| --- | --- | --- |
| ``time_s`` | (K,) | sample time [s] |
| ``base_pos_m`` | (K, 3) | base origin, world frame [m] |
| ``base_quat_wxyz`` | (K, 4) | base orientation, world <- base |
| ``base_lin_vel_m_s`` | (K, 3) | base origin velocity, world frame [m/s] |
| ``joint_pos_rad`` | (K, J) | actuated joint angles, ``joint_names`` order [rad] |
| ``joint_target_rad`` | (K, J) | position targets acting at the sample [rad] |
| ``joint_torque_nm`` | (K, J) | actuator torques [N m] (NaN for non-servo actuators) |
| ``command`` | (K, 3) | velocity command (vx [m/s], vy [m/s], yaw rate [rad/s]), base frame |
| ``contact_<LEG>_foot``, ``contact_<LEG>_knee`` | (K,) | the foot / knee wheel touches (LEG in LF RF LH RH) |
| ``giim_rad`` | (K,) | gravito-inertial inclination margin [rad] |
| ``joint_names`` | (J,) | the joints, MJCF order |

World frame: on the ``plane`` terrain the floor is z = 0 and gravity is rotated by the slope.
"""

from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from kneedesign.errors import ParameterError
from kneedesign.fsutil import write_bytes, write_text
from kneedesign.names import LEGS

TRACE_KEYS = ("time_s", "base_pos_m", "base_quat_wxyz", "base_lin_vel_m_s", "joint_pos_rad", "joint_target_rad",
              "joint_torque_nm", "command", *(f"contact_{leg}_{part}" for leg in LEGS for part in ("foot", "knee")),
              "giim_rad", "joint_names")


def trace_arrays(result) -> dict[str, np.ndarray]:
    """The ``trace.npz`` arrays of a result run with ``keep_trace=True`` (see the module docstring)."""
    tr = result.trace
    if tr is None:
        raise ParameterError("trace_arrays: the result has no trace (run with keep_trace=True)")
    k = len(tr.t_s)
    j = len(tr.joint_names)

    def joint(a):
        return np.full((k, j), np.nan) if a is None else np.asarray(a, float)

    out = {"time_s": tr.t_s, "base_pos_m": tr.base_pos_m, "base_quat_wxyz": tr.base_quat_wxyz,
           "base_lin_vel_m_s": tr.base_lin_vel_m_s, "joint_pos_rad": joint(tr.joint_pos_rad),
           "joint_target_rad": joint(tr.joint_target_rad), "joint_torque_nm": joint(tr.joint_torque_nm),
           "command": tr.command}
    for i, leg in enumerate(LEGS):
        out[f"contact_{leg}_foot"] = tr.foot[:, i]
        out[f"contact_{leg}_knee"] = tr.knee[:, i]
    out["giim_rad"] = tr.giim_rad
    out["joint_names"] = np.array(tr.joint_names, dtype=str)
    return out


def write_trace_npz(path: Path, result) -> Path:
    """Write ``trace.npz`` atomically (temporary file, then rename)."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **trace_arrays(result))
    write_bytes(Path(path), buf.getvalue())
    return Path(path)


def write_metrics_json(path: Path, result, extra: dict | None = None) -> Path:
    """Write ``metrics.json``: ``extra`` (e.g. the build label), the metrics and the case, atomically."""
    doc = {**(extra or {}), **result.metrics(), "case": result.case.as_dict()}
    write_text(Path(path), json.dumps(doc, indent=1, default=_jsonable) + "\n")
    return Path(path)


def _jsonable(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, (tuple, np.ndarray)):
        return list(v)
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")

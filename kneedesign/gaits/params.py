"""Gait parameters as data: ``cad/gaits.toml``, one table per gait, read and validated here only.

Every key has a unit in its name and a closed valid range; a bad value raises :class:`ParameterError` in one
line naming the key, the value and the range (the CLI turns it into exit 2).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any, Mapping

from kneedesign.errors import InputFileError, ParameterError

GAITS_TOML = Path(__file__).resolve().parents[2] / "cad" / "gaits.toml"


@dataclass(frozen=True)
class TrotParams:
    period_s: float
    duty: float
    step_height_m: float
    base_height_m: float
    stance_width_m: float
    raibert_gain_s: float
    raibert_max_m: float
    heading_gain_1_s: float
    start_heading_gain_1_s: float
    start_heading_s: float
    max_yaw_rate_rad_s: float
    velocity_filter_s: float
    gravity_filter_s: float
    reach_m: float
    velocity_gain: float


@dataclass(frozen=True)
class CreepParams:
    period_s: float
    shift_fraction: float
    unload_fraction: float
    cross_shift_share: float
    start_s: float
    step_height_m: float
    base_height_m: float
    stance_width_m: float
    margin_m: float
    heading_gain_1_s: float
    max_yaw_rate_rad_s: float
    gravity_filter_s: float
    rated_speed_m_s: float
    max_speed_m_s: float


@dataclass(frozen=True)
class CrawlParams:
    control_hz: float
    period_s: float
    duty: float
    diagonal_lag: float
    step_height_m: float
    roll_in: float
    base_height_m: float
    steer_height_m: float
    stance_width_m: float
    foot_press_m: float
    heading_gain_1_s: float
    max_yaw_rate_rad_s: float
    max_speed_m_s: float
    command_filter_s: float
    start_s: float
    min_clearance_m: float
    kfe_speed_limit_rad_s: float
    torque_limit_nm: float


#: valid closed range of every key, per gait
RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "trot": {
        "period_s": (0.2, 2.0), "duty": (0.5, 0.9), "step_height_m": (0.0, 0.2), "base_height_m": (0.2, 0.6),
        "stance_width_m": (-0.1, 0.2), "raibert_gain_s": (0.0, 1.0), "raibert_max_m": (0.0, 0.2),
        "heading_gain_1_s": (0.0, 10.0), "start_heading_gain_1_s": (0.0, 10.0), "start_heading_s": (0.0, 5.0),
        "max_yaw_rate_rad_s": (0.0, 5.0), "velocity_filter_s": (0.0, 2.0),
        "gravity_filter_s": (0.0, 5.0), "reach_m": (0.0, 0.1), "velocity_gain": (0.0, 5.0),
    },
    "creep": {
        "period_s": (1.0, 20.0), "shift_fraction": (0.1, 0.7), "unload_fraction": (0.02, 0.25),
        "cross_shift_share": (0.5, 0.9),
        "start_s": (0.1, 5.0), "step_height_m": (0.0, 0.2),
        "base_height_m": (0.2, 0.6), "stance_width_m": (-0.1, 0.2), "margin_m": (0.0, 0.2),
        "heading_gain_1_s": (0.0, 10.0), "max_yaw_rate_rad_s": (0.0, 2.0), "gravity_filter_s": (0.0, 5.0),
        "rated_speed_m_s": (0.0, 0.5), "max_speed_m_s": (0.0, 0.5),
    },
    "crawl": {
        "control_hz": (50.0, 500.0), "period_s": (0.2, 4.0), "duty": (0.5, 0.95), "diagonal_lag": (0.0, 0.5),
        "step_height_m": (0.0, 0.15), "roll_in": (0.0, 0.6), "base_height_m": (0.05, 0.4), "steer_height_m": (0.05, 0.4),
        "stance_width_m": (-0.1, 0.2), "foot_press_m": (-0.05, 0.05), "heading_gain_1_s": (0.0, 10.0), "max_yaw_rate_rad_s": (0.0, 5.0),
        "max_speed_m_s": (0.0, 2.0), "command_filter_s": (0.0, 5.0), "start_s": (0.0, 5.0), "min_clearance_m": (0.0, 0.1),
        "kfe_speed_limit_rad_s": (1.0, 50.0), "torque_limit_nm": (1.0, 500.0),
    },
}
CLASSES = {"trot": TrotParams, "creep": CreepParams, "crawl": CrawlParams}


def _check(gait: str, values: Mapping[str, Any], where: str) -> dict[str, float]:
    ranges = RANGES[gait]
    names = [f.name for f in fields(CLASSES[gait])]
    for key in values:
        if key not in ranges:
            raise ParameterError(f"{where}: unknown {gait} parameter {key!r}; valid: {', '.join(names)}")
    out = {}
    for key, value in values.items():
        lo, hi = ranges[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not lo <= value <= hi:
            raise ParameterError(f"{where}: {gait}.{key} = {value!r} is outside the valid range [{lo:g}, {hi:g}]")
        out[key] = float(value)
    return out


def load_gait(gait: str, overrides: Mapping[str, Any] | None = None, path: Path | None = None):
    """The validated parameters of ``gait`` from ``path`` (default ``cad/gaits.toml``), then ``overrides``."""
    if gait not in CLASSES:
        raise ParameterError(f"gait = {gait!r} is unknown; valid: {', '.join(CLASSES)}")
    path = Path(path) if path is not None else GAITS_TOML
    try:
        raw = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
        raise InputFileError(f"{path}: cannot read the gait parameters: {e}") from None
    table = raw.get(gait)
    if not isinstance(table, dict):
        raise InputFileError(f"{path}: no [{gait}] table")
    values = _check(gait, table, str(path))
    missing = [f.name for f in fields(CLASSES[gait]) if f.name not in values]
    if missing:
        raise InputFileError(f"{path}: [{gait}] lacks {', '.join(missing)}")
    params = CLASSES[gait](**values)
    if overrides:
        params = replace(params, **_check(gait, overrides, "override"))
    return params

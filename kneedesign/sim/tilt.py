"""Tilt table (the paper's inclinable testbed, in simulation): ramp the slope from 0 until failure."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Sequence

from kneedesign.errors import ParameterError
from kneedesign.sim.engine import Case, CaseResult, run_cases

TILT_RATE_RAD_S = math.radians(1.0)
"""Default ramp rate: slow enough that the CoM acceleration stays small (quasi-static)."""
TILT_MAX_RAD = math.radians(50.0)
"""Default end of the ramp."""


def tilt_case(case: Case, rate_rad_s: float = TILT_RATE_RAD_S, max_slope_rad: float = TILT_MAX_RAD) -> Case:
    """``case`` turned into a tilt-table case (slope 0 during settle, then ramping at ``rate_rad_s``)."""
    if not (0.0 < rate_rad_s <= 1.0):
        raise ParameterError(f"tilt rate {math.degrees(rate_rad_s):.3g} deg/s: valid range (0, 57.3]")
    return replace(case, slope_rad=max_slope_rad, tilt_rate_rad_s=rate_rad_s)


def tilt_duration_s(case: Case, margin_s: float = 0.5) -> float:
    """Simulated time for the whole ramp of a tilt case plus ``margin_s``."""
    return case.settle_s + case.slope_rad / case.tilt_rate_rad_s + margin_s


def run_tilt_table(model, cases: Sequence[Case], sample_hz: float = 100.0, nthread: int | None = None,
                   keep_trace: bool = False, **kwargs) -> list[CaseResult]:
    """Run tilt cases (see :func:`tilt_case`) to the end of their longest ramp.

    Each result has ``failure_mode`` ("tumble", "slide" or None if it survived the ramp) and
    ``failure_slope_rad`` (the onset angle). Extra keyword arguments go to :func:`run_cases`.
    """
    if any(c.tilt_rate_rad_s <= 0.0 for c in cases):
        raise ParameterError("run_tilt_table: every case needs tilt_rate_rad_s > 0 (use tilt_case)")
    duration = max(tilt_duration_s(c) for c in cases)
    return run_cases(model, cases, sample_hz=sample_hz, duration_s=duration, nthread=nthread,
                     keep_trace=keep_trace, **kwargs)

"""Where the knee parts sit: pure functions of the design (shank frame of a LEFT leg).

Shank frame: origin on the KFE axis at the KFE drive output face; x forward, y outward (away from the
body), z up at q = 0. The KFE drive housing occupies r <= 0.05 m about the y axis for y <= 0.
Right legs use the same geometry rotated 180 deg about z (every part is symmetric in x).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import Design

#: ANYmal C: the foot-sphere centre sits 0.0225 m above the foot frame (anymal_c_facts.yaml).
FOOT_SPHERE_ABOVE_FRAME_M = 0.0225
#: Radial gap kept between the bracket and the KFE drive housing [m].
DRIVE_GAP_M = 0.002


@dataclass(frozen=True)
class KneeLayout:
    """Key points of the knee assembly [m], shank frame, left leg."""

    shin_pivot_m: np.ndarray        # shin axis meets the KFE-axis height here; the tilt turns about x here
    shin_axis: np.ndarray           # unit vector from the KFE end toward the foot
    wheel_center_m: np.ndarray
    wheel_axis: np.ndarray
    bolt_positions_m: np.ndarray    # (n, 3) bolt-hole centres on the flange face (y = 0)
    clamp_center_m: np.ndarray
    clamp_top_s_m: float            # distance along the shin axis from the pivot to the clamp top
    shin_end_s_m: float             # where the tube meets the foot sphere
    foot_frame_m: np.ndarray
    foot_sphere_center_m: np.ndarray

    def point_on_shin(self, s_m: float) -> np.ndarray:
        return self.shin_pivot_m + s_m * self.shin_axis


def knee_layout(d: Design) -> KneeLayout:
    th = math.radians(d.shin_tilt_deg)
    pivot = np.array([0.0, d.shin_lateral_offset_m, 0.0])
    axis = np.array([0.0, math.sin(th), -math.cos(th)])  # R_x(tilt) (0, 0, -1): outward for tilt > 0
    n = d.bracket_bolt_count
    phi = 2 * math.pi * np.arange(n) / n + math.pi / n
    bolts = np.stack([d.bracket_bolt_circle_radius_m * np.cos(phi), np.zeros(n),
                      d.bracket_bolt_circle_radius_m * np.sin(phi)], axis=1)
    s_sphere = d.shin_length_m - FOOT_SPHERE_ABOVE_FRAME_M
    s_end = s_sphere - d.foot_radius_m  # the tube end touches the foot sphere on its axis
    return KneeLayout(
        shin_pivot_m=pivot,
        shin_axis=axis,
        wheel_center_m=np.array([0.0, d.wheel_lateral_offset_m, -d.wheel_radial_offset_m]),
        wheel_axis=np.array([0.0, 1.0, 0.0]),
        bolt_positions_m=bolts,
        clamp_center_m=pivot + (d.bracket_clamp_offset_m + d.bracket_clamp_length_m / 2) * axis,
        clamp_top_s_m=d.bracket_clamp_offset_m,
        shin_end_s_m=s_end,
        foot_frame_m=pivot + d.shin_length_m * axis,
        foot_sphere_center_m=pivot + s_sphere * axis,
    )

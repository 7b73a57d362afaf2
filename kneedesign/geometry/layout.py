"""Where the knee parts sit: pure functions of the design (shank frame of a LEFT leg).

Shank frame (the URDF's `<LEG>_SHANK` link frame): origin on the KFE axis at the KFE drive output face,
y outward (away from the body) along the KFE axis, -z along the shin as seen from the side. With the
knee modification it is the stock ANYmal C shank frame (axes parallel to base at q = 0) turned about the
KFE axis by the *shin pitch* `shin_pitch_rad(d)` = asin(shin_forward_offset_m / shin_length_m), foot
forward on front legs and backward on hind legs, so that at tilt 0 the foot frame lands on the stock
KFE-to-foot vector (0.08795, -0.33797) m. In the shank frame every part is symmetric in x; right legs
use the same geometry rotated 180 deg about z. The KFE drive housing occupies r <= 0.05 m about the
y axis for y <= 0. (One bracket mesh serves every leg: on the robot its bolt circle sits turned by the
pitch against the drive output, the front legs' one way and the hind legs' the other.)

The outward tilt turns the shin about the shank frame's x axis (perpendicular to the shin in the leg's
sagittal plane) through the pivot: the shin leaves the sagittal plane by exactly the tilt angle, the
foot moves outwards by `shin_length_m * sin(tilt)` and its sagittal components shrink by cos(tilt).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..params import Design

#: ANYmal C: the foot-sphere centre sits 0.0225 m above the foot frame
#: (robot_description/sources/anymal_c_facts.yaml, foot_contact.sphere_centre_above_foot_frame).
FOOT_SPHERE_ABOVE_FRAME_M = 0.0225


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


def shin_pitch_rad(d: Design) -> float:
    """Angle [rad] from the stock shank frame to ours about the KFE axis, front-leg sign: > 0 = foot forward.

    In URDF terms the front legs' KFE joint origin turns by -pitch about +y and the hind legs' by +pitch.
    """
    return math.asin(d.shin_forward_offset_m / d.shin_length_m)


def stock_from_shank(d: Design, front: bool = True) -> np.ndarray:
    """Rotation (3, 3) taking shank-frame vectors of a left leg into the stock (base-aligned) shank frame."""
    a = -shin_pitch_rad(d) if front else shin_pitch_rad(d)  # R_y(a): foot at -z goes to x = -sin(a) L
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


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

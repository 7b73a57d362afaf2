"""Numerical tolerances, named once (as trimesh's ``tol``): what each guards and why it is that size.

Every module takes its tolerances from here instead of writing bare ``1e-12`` literals. The values sit far
above float64 rounding of the quantities they guard (about 1e-16 relative) and far below anything a design
can resolve (0.1 mm, 0.1 deg, a physics step of 2.5 ms). Units are in the names, as everywhere.
"""

ZERO_NORM = 1e-12
"""A norm (of an axis, a slope gradient, a speed, a sum of weights) below which the quantity counts as zero:
it is not divided by, and a direction is not taken from it. Any unit; the guarded quantities are of order
1e-3 or more when they are not zero."""

TIME_EDGE_S = 1e-12
"""A time within this of an edge (the end of the settling time, a window around a gait switch) counts as on it
[s]: sample times are sums of 2.5 ms steps and carry rounding of ~1e-15 s."""

ROUNDING_REL = 1e-12
"""Relative slack when a computed value is compared with the bound it was made to meet: a distance with the
radius of the sphere that covers it, a unit quaternion's norm with 1 (renormalising a unit quaternion by
its own norm would move it by an ulp)."""

ROUNDING_M = 1e-12
"""Absolute slack [m] when a fitted radius is compared with the length it was set from (a tread edge radius)."""

QUAT_ALIGNED = 1e-12
"""Components of a unit quaternion at or below this are zero: a frame is taken as exactly aligned with its
parent (MJCF frames are written with 9 significant digits, so a real turn is far larger)."""

FLOOR_GUARD = 1e-9
"""Added before flooring a ratio that is a whole number up to rounding (complete windows of a run, steps in a
resampling period), so 2.9999999999 counts as 3 [-]."""

BOUND_TOL = 1e-9
"""Every parameter range bound is compared with this tolerance, relative to the bound (absolute below 1):
derived bounds carry float rounding (flange 0.006 + half width 0.02 gives 0.026000000000000002), and a
value equal to the bound an error message prints must be accepted (kneedesign.params)."""

COLLINEAR_SIN = 1e-9
"""Hull turns with |sin(angle)| at or below this count as straight (the middle point is dropped;
kneedesign.stability)."""

NORMAL_MIN_M2 = 1e-12
"""Face normals shorter than this mean the CoG lies on the tumbling axis [m^2] (kneedesign.stability)."""

MIN_VOLUME_M3 = 1e-12
"""A part mesh enclosing less than this is degenerate (0.001 mm^3; a knee part is > 1e3 mm^3) [m^3]
(kneedesign.decompose.meshutil)."""

ON_AXIS_TOL_M = 1e-9
"""Below this sagittal lever a point lies on the KFE axis (its KFE angle is then free) [m]
(kneedesign.gaits.kinematics)."""

PARALLEL_SIN = 1e-15
"""A rotation axis shorter than this has no direction (an axis-angle from z to a direction already along z)
[-] (kneedesign.geometry.mesh); sin of the angle, so 1e-15 is below any printed-part tilt."""

CENTRE_SWING_M2 = 1e-15
"""Amplitude of the swing of a squared centre distance over a turn, a - b cos(angle), below which it does
not depend on the angle [m^2]: a bounding-sphere centre on the joint axis (kneedesign.clearance.sweep; a
real offset of 0.1 mm gives 1e-8)."""

WEIGHT_FLOOR = 1e-30
"""Added to non-negative weights before they are normalised, so that all-zero weights share equally
(the ring pieces of a revolved part, kneedesign.decompose.hulls) [-]."""

DIVIDE_GUARD = 1e-300
"""Floor of a denominator (a norm, a sum of magnitudes) that only keeps a division finite: where the true
value is this small the quotient is masked out, clipped or multiplied by zero, so no kept number changes."""

__all__ = ["BOUND_TOL", "CENTRE_SWING_M2", "COLLINEAR_SIN", "DIVIDE_GUARD", "FLOOR_GUARD", "MIN_VOLUME_M3", "NORMAL_MIN_M2",
           "ON_AXIS_TOL_M", "PARALLEL_SIN", "QUAT_ALIGNED", "ROUNDING_M", "ROUNDING_REL", "TIME_EDGE_S", "WEIGHT_FLOOR",
           "ZERO_NORM"]

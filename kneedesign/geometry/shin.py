"""Shin tube (tilted outwards about the leg's forward axis) and foot sphere. Shank frame, metres."""

from __future__ import annotations

import manifold3d as mf

from ..params import Design
from .layout import KneeLayout
from .mesh import Primitive, cylinder, to_trimesh


def shin_tube(d: Design, start_m, axis, length_m: float, bore_start_m) -> mf.Manifold:
    """The shin tube's solid from `start_m` along `axis` (unit) for `length_m`; its bore, when it has one,
    runs from `bore_start_m` (1 cm before the start) to 1 cm past the end. The one shin-tube shape: the
    `shin` part and the load check's analysed piece (in its own frame) are both this."""
    tube = cylinder(start_m, axis, length_m, d.shin_outer_diameter_m / 2, d.mesh_segments)
    if d.shin_inner_diameter_m > 0:
        tube = tube - cylinder(bore_start_m, axis, length_m + 0.02, d.shin_inner_diameter_m / 2, d.mesh_segments)
    return tube


def shin_solid(d: Design, lay: KneeLayout) -> tuple[mf.Manifold, list[Primitive]]:
    s0, s1 = lay.clamp_top_s_m, lay.shin_end_s_m
    tube = shin_tube(d, lay.point_on_shin(s0), lay.shin_axis, s1 - s0, lay.point_on_shin(s0 - 0.01))
    prim = Primitive(to_trimesh(tube, "shin"), "ring", tuple(lay.shin_pivot_m), tuple(lay.shin_axis))
    return tube, [prim]


def foot_solid(d: Design, lay: KneeLayout) -> tuple[mf.Manifold, list[Primitive]]:
    ball = mf.Manifold.sphere(d.foot_radius_m, d.mesh_segments).translate(tuple(lay.foot_sphere_center_m))
    return ball, [Primitive(to_trimesh(ball, "foot"), "convex")]

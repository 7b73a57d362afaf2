"""Shin tube (tilted outwards about the leg's forward axis) and foot sphere. Shank frame, metres."""

from __future__ import annotations

import manifold3d as mf

from ..params import Design
from .layout import KneeLayout
from .mesh import Primitive, cylinder, to_trimesh


def shin_solid(d: Design, lay: KneeLayout) -> tuple[mf.Manifold, list[Primitive]]:
    seg = d.mesh_segments
    s0, s1 = lay.clamp_top_s_m, lay.shin_end_s_m
    p0 = lay.point_on_shin(s0)
    tube = cylinder(p0, lay.shin_axis, s1 - s0, d.shin_outer_diameter_m / 2, seg)
    if d.shin_inner_diameter_m > 0:
        tube = tube - cylinder(lay.point_on_shin(s0 - 0.01), lay.shin_axis, s1 - s0 + 0.02,
                               d.shin_inner_diameter_m / 2, seg)
    prim = Primitive(to_trimesh(tube, "shin"), "ring", tuple(lay.shin_pivot_m), tuple(lay.shin_axis))
    return tube, [prim]


def foot_solid(d: Design, lay: KneeLayout) -> tuple[mf.Manifold, list[Primitive]]:
    ball = mf.Manifold.sphere(d.foot_radius_m, d.mesh_segments).translate(tuple(lay.foot_sphere_center_m))
    return ball, [Primitive(to_trimesh(ball, "foot"), "convex")]

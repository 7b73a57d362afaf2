"""Knee bracket (SLS-printed PA12): flange on the KFE drive output, wheel axle, arm and shin clamp.

Shank frame of a left leg (see `layout`). Units: metres.
"""

from __future__ import annotations

import manifold3d as mf

from ..params import KFE_DRIVE_RADIUS_M, Design
from .layout import DRIVE_GAP_M, KneeLayout
from .mesh import Primitive, box, cylinder, to_trimesh
from .wheel import hex_prism, hub_bore_radius_m

Y_AXIS = (0.0, 1.0, 0.0)
#: the clamp ring's decomposition primitive reaches this far into the cap disc [m]
RING_OVERLAP_M = 1e-6


def bracket_solid(d: Design, lay: KneeLayout) -> tuple[mf.Manifold, list[Primitive]]:
    seg = d.mesh_segments
    t_f, r_f = d.bracket_flange_thickness_m, d.bracket_flange_radius_m
    wall = d.bracket_wall_thickness_m
    r_o = d.shin_outer_diameter_m / 2
    r_c = r_o + wall
    wc = lay.wheel_center_m
    y_in = d.wheel_lateral_offset_m - d.wheel_width_m / 2
    y_out = d.wheel_lateral_offset_m + d.wheel_width_m / 2
    flange = cylinder((0, 0, 0), Y_AXIS, t_f, r_f, seg)
    # spacer from the flange to the wheel's inner face, then the axle through the hub and a retaining cap
    spacer = cylinder((wc[0], t_f - 1e-4, wc[2]), Y_AXIS, y_in - t_f + 1e-4, d.wheel_hub_radius_m, seg)
    axle = hex_prism(wc, y_in - 1e-4, y_out + 1e-4, hub_bore_radius_m(d))  # the hex axle keys the wheel
    cap = cylinder((wc[0], y_out, wc[2]), Y_AXIS, wall, 0.8 * d.wheel_hub_radius_m, seg)
    # arm: hull of a slab at the lower flange and a cap disc closing the clamp top
    a = axis = lay.shin_axis
    top = lay.point_on_shin(lay.clamp_top_s_m - wall)
    clamp_cap = cylinder(top, axis, wall, r_c, seg)
    slab = box((-r_c, 0.0, -r_f), (r_c, t_f, -0.3 * r_f))
    arm = mf.Manifold.batch_hull([slab, clamp_cap])
    # the clamp ring starts exactly where the cap disc ends: an overlap of the two coincident cylinders would
    # leave 0.1 mm slivers in the surface (and tiny elements in the FEA mesh). Its primitive, used for the
    # decomposition, reaches RING_OVERLAP_M into the cap, so that it cuts the part through solid material
    # instead of touching the bore's ceiling (a face-to-face touch leaves flat slivers in the intersection)
    ring_len = d.bracket_clamp_length_m
    ring = cylinder(lay.point_on_shin(lay.clamp_top_s_m), a, ring_len, r_c, seg)
    prims = [("convex", flange), ("convex", spacer), ("convex", axle), ("convex", cap), ("convex", arm),
             ("ring", ring)]
    body = mf.Manifold.batch_boolean([p for _, p in prims], mf.OpType.Add)
    prims[-1] = ("ring", cylinder(lay.point_on_shin(lay.clamp_top_s_m - RING_OVERLAP_M), a, ring_len + RING_OVERLAP_M,
                                  r_c, seg))
    bore = cylinder(lay.point_on_shin(lay.clamp_top_s_m), a, d.bracket_clamp_length_m + 0.01, r_o, seg)
    holes = [cylinder((p[0], -0.01, p[2]), Y_AXIS, t_f + 0.02, d.bracket_bolt_diameter_m / 2, max(16, seg // 4))
             for p in lay.bolt_positions_m]
    drive = cylinder((0, -0.3, 0), Y_AXIS, 0.3, KFE_DRIVE_RADIUS_M + DRIVE_GAP_M, seg)
    body = body - mf.Manifold.batch_boolean([bore, drive] + holes, mf.OpType.Add)
    pieces = [Primitive(to_trimesh(p, "knee_bracket primitive"), kind,
                        tuple(lay.shin_pivot_m) if kind == "ring" else (0.0, 0.0, 0.0),
                        tuple(a) if kind == "ring" else Y_AXIS) for kind, p in prims]
    return body, pieces

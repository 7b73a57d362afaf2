"""Knee wheel: rounded tyre rim, hub, spokes or a holed web, optional grousers.

Built in the wheel frame: centre at the origin, axle along +y. Units: metres.
"""

from __future__ import annotations

import math

import manifold3d as mf
import numpy as np

from ..params import Design
from .mesh import Primitive, box, cylinder, to_trimesh, transform

Y_AXIS = (0.0, 1.0, 0.0)


def _revolve_about_y(cs: mf.CrossSection, segments: int) -> mf.Manifold:
    """Revolve a (radius, axial) profile; manifold revolves about its z, we want the axle on y."""
    solid = cs.revolve(segments)
    R = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])  # z -> y
    return transform(solid, R, (0, 0, 0))


def rim_profile(d: Design) -> mf.CrossSection:
    """Tyre cross-section in (r, y): [R - rim, R] x [-w/2, w/2] with outer corners rounded by e."""
    R, w, e = d.wheel_radius_m, d.wheel_width_m, d.wheel_tread_edge_radius_m
    r_in = R - d.wheel_rim_thickness_m
    seg = d.mesh_segments
    hw = w / 2
    corners = [mf.CrossSection.circle(e, seg).translate((R - e, s * (hw - e))) for s in (-1, 1)]
    inner = mf.CrossSection.square((1e-4, w)).translate((min(r_in, R - e) - 1e-3, -hw))
    rounded = mf.CrossSection.batch_hull(corners + [inner])
    keep = mf.CrossSection.square((R - r_in + 1e-3, w)).translate((r_in, -hw))
    return rounded ^ keep


def hub_bore_radius_m(d: Design) -> float:
    """Radius of the hub bore, which the bracket's axle fills."""
    return 0.5 * d.wheel_hub_radius_m


def wheel_solid(d: Design) -> tuple[mf.Manifold, list[Primitive]]:
    """The wheel as one manifold plus its positive primitives (wheel frame)."""
    seg = d.mesh_segments
    R, w = d.wheel_radius_m, d.wheel_width_m
    r_in = R - d.wheel_rim_thickness_m
    hub_r, bore_r = d.wheel_hub_radius_m, hub_bore_radius_m(d)
    rim = _revolve_about_y(rim_profile(d), seg)
    hub = _revolve_about_y(mf.CrossSection.square((hub_r - bore_r, w)).translate((bore_r, -w / 2)), seg)
    prims = [("ring", rim), ("ring", hub)]
    t = d.wheel_web_thickness_m
    if d.wheel_spoke_count > 0:
        sw = d.wheel_spoke_width_m
        for k in range(d.wheel_spoke_count):
            ang = 2 * math.pi * k / d.wheel_spoke_count
            c, s = math.cos(ang), math.sin(ang)
            Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
            spoke = transform(box((hub_r - 1e-3, -t / 2, -sw / 2), (r_in + 1e-3, t / 2, sw / 2)), Ry, (0, 0, 0))
            prims.append(("convex", spoke))
    else:
        web = _revolve_about_y(mf.CrossSection.square((r_in - hub_r + 2e-3, t)).translate((hub_r - 1e-3, -t / 2)), seg)
        prims.append(("ring", web))
    body = mf.Manifold.batch_boolean([p for _, p in prims], mf.OpType.Add)
    if d.wheel_spoke_count == 0 and d.wheel_hole_count > 0:
        r_m = (hub_r + r_in) / 2
        r_h = min(0.3 * (r_in - hub_r), 0.4 * math.pi * r_m / d.wheel_hole_count)
        holes = []
        for k in range(d.wheel_hole_count):
            ang = 2 * math.pi * k / d.wheel_hole_count
            p0 = (r_m * math.cos(ang), -t, r_m * math.sin(ang))
            holes.append(cylinder(p0, Y_AXIS, 2 * t, r_h, max(16, seg // 4)))
        body = body - mf.Manifold.batch_boolean(holes, mf.OpType.Add)
    if d.wheel_grouser_count > 0:
        e = d.wheel_tread_edge_radius_m
        hz = max(w / 2 - e, w / 4)
        gw, h = d.wheel_grouser_width_m, d.wheel_grouser_height_m
        lugs = []
        for k in range(d.wheel_grouser_count):
            ang = 2 * math.pi * (k + 0.5) / d.wheel_grouser_count
            c, s = math.cos(ang), math.sin(ang)
            Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
            lug = transform(box((R - d.wheel_rim_thickness_m / 2, -hz, -gw / 2), (R + h, hz, gw / 2)), Ry, (0, 0, 0))
            lugs.append(lug)
            prims.append(("convex", lug))
        body = body + mf.Manifold.batch_boolean(lugs, mf.OpType.Add)
    out = [Primitive(to_trimesh(p, "knee_wheel primitive"), kind, (0.0, 0.0, 0.0), Y_AXIS) for kind, p in prims]
    return body, out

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


def barrel_profile(d: Design) -> mf.CrossSection:
    """Tyre cross-section in (r, y) from the axle out: [0, R] x [-w/2, w/2], outer corners rounded by e.

    Revolved, it is the convex "barrel" the rim segments are cut from.
    """
    R, w, e = d.wheel_radius_m, d.wheel_width_m, d.wheel_tread_edge_radius_m
    hw = w / 2
    corners = [mf.CrossSection.circle(e, TREAD_PROFILE_SEGMENTS).translate((R - e, s * (hw - e))) for s in (-1, 1)]
    beyond_axle = mf.CrossSection.square((1e-4, w)).translate((-1e-3, -hw))
    rounded = mf.CrossSection.batch_hull(corners + [beyond_axle])
    return rounded ^ mf.CrossSection.square((R + 1e-3, w)).translate((0.0, -hw))  # clipped at the axle


def hub_bore_radius_m(d: Design) -> float:
    """Across-flats half-width of the hexagonal hub bore, which the bracket's hex axle fills."""
    return 0.5 * d.wheel_hub_radius_m


#: Convex pieces a part may be split into (the decomposition's hull budget).
MAX_PIECES = 32


def rim_segment_count(d: Design) -> int:
    """Flat inner facets of the rim: as many as fit 32 convex pieces beside hub, spokes and grousers."""
    others = HUB_FACETS + (d.wheel_spoke_count or WEB_PIECES)  # grousers join the rim segments
    return int(min(MAX_PIECES, max(12, MAX_PIECES - others)))


HUB_FACETS = 6
#: Convex sectors of a solid web (spoke count 0)
WEB_PIECES = 6
#: Segments per full circle of the tyre-edge profile, and revolve stations per rim segment: few enough
#: that each convex rim segment has under 64 vertices (sagitta 0.1 mm at a 20 mm edge radius).
TREAD_PROFILE_SEGMENTS = 32
STATIONS_PER_RIM_SEGMENT = 3


def hex_prism(center, y0: float, y1: float, apothem_m: float) -> mf.Manifold:
    """Hexagonal prism along y with flats at `apothem_m`, oriented like the hub bore's facets."""
    r = apothem_m / math.cos(math.pi / HUB_FACETS)
    pts = [(center[0] + r * math.cos(a), y, center[2] + r * math.sin(a))
           for a in (2 * math.pi * k / HUB_FACETS + math.pi / HUB_FACETS for k in range(HUB_FACETS))
           for y in (y0, y1)]
    return mf.Manifold.hull_points(pts)


def _facet_segments(outer: mf.Manifold, apothem_m: float, n: int, half_width_m: float,
                    reach_m: float) -> list[mf.Manifold]:
    """Convex pieces of `outer` (a convex solid of revolution about y) outside a regular n-gon prism.

    Piece k is `outer` intersected with the prism between the n-gon's side k and radius `reach_m`
    (a convex trapezoid in x-z): every piece is convex, so its hull is exact. The inner face of a piece
    is its own side's plane, so the facets meet at the n-gon's corners, within the 1 mrad overlap.
    """
    half = math.pi / n
    overlap = 1e-3  # [rad] neighbours overlap so their union fuses (exactly touching solids stay apart)
    out = []
    for k in range(n):
        mid = 2 * math.pi * k / n
        pts = []
        for a in (mid - half - overlap, mid + half + overlap):
            for r in (apothem_m / math.cos(half), reach_m / math.cos(half)):
                for y in (-half_width_m, half_width_m):
                    pts.append((r * math.cos(a), y, r * math.sin(a)))
        wedge = mf.Manifold.hull_points(pts)
        out.append(outer ^ wedge)
    return out


def wheel_solid(d: Design) -> tuple[mf.Manifold, list[Primitive]]:
    """The wheel as one manifold plus its positive primitives (wheel frame).

    The rim and the hub are unions of convex segments: the rim has flat inner facets and the hub a
    hexagonal bore (which also keys the wheel on the bracket's hex axle), so the collision hulls of
    the segments are exact.
    """
    seg = d.mesh_segments
    R, w = d.wheel_radius_m, d.wheel_width_m
    r_in = R - d.wheel_rim_thickness_m
    hub_r, bore_r = d.wheel_hub_radius_m, hub_bore_radius_m(d)
    n_rim = rim_segment_count(d)
    barrel = _revolve_about_y(barrel_profile(d), STATIONS_PER_RIM_SEGMENT * n_rim)
    rim = _facet_segments(barrel, r_in, n_rim, w, 1.5 * R)
    hub_solid = cylinder((0, -w / 2, 0), Y_AXIS, w, hub_r, HUB_FACETS * max(2, seg // (2 * HUB_FACETS)))
    hub = _facet_segments(hub_solid, bore_r, HUB_FACETS, w, 1.5 * hub_r)
    prims = [("convex", p) for p in rim + hub]
    t = d.wheel_web_thickness_m
    if d.wheel_spoke_count > 0:
        sw = d.wheel_spoke_width_m
        for k in range(d.wheel_spoke_count):
            ang = 2 * math.pi * k / d.wheel_spoke_count
            c, s = math.cos(ang), math.sin(ang)
            Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
            spoke = transform(box((0.5 * (bore_r + hub_r), -t / 2, -sw / 2), (r_in + 1e-3, t / 2, sw / 2)), Ry, (0, 0, 0))
            prims.append(("convex", spoke))
    else:
        disc = cylinder((0, -t / 2, 0), Y_AXIS, t, r_in + 1e-3, seg)
        prims += [("convex", p) for p in _facet_segments(disc, 0.9 * hub_r, WEB_PIECES, t, 1.5 * r_in)]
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
    body = body - hex_prism((0.0, 0.0, 0.0), -w, w, bore_r)  # the facets' 1 mrad overlaps stay out of the bore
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
        body = body + mf.Manifold.batch_boolean(lugs, mf.OpType.Add)
        # within the hull budget, each grouser joins the rim segment it stands on (a slightly larger hull)
        for k, lug in enumerate(lugs):
            ang = -2 * math.pi * (k + 0.5) / d.wheel_grouser_count  # the lug's angle atan2(z, x)
            i = int(round(ang / (2 * math.pi / n_rim))) % n_rim
            prims[i] = ("convex", mf.Manifold.batch_hull([prims[i][1], lug]))
    out = [Primitive(to_trimesh(p, "knee_wheel primitive"), kind, (0.0, 0.0, 0.0), Y_AXIS) for kind, p in prims]
    return body, out

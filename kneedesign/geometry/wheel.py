"""Knee wheel: rounded tyre rim, hub, spokes or a holed web, optional grousers.

Built in the wheel frame: centre at the origin, axle along +y. Units: metres.
"""

from __future__ import annotations

import math

import manifold3d as mf
import numpy as np

from ..params import HUB_FACETS, Design, axle_apothem_m, hub_segments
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
    return axle_apothem_m(d)


#: Convex pieces a part may be split into (the decomposition's hull budget).
MAX_PIECES = 32


def rim_segment_count(d: Design) -> int:
    """Flat inner facets of the rim: as many as fit 32 convex pieces beside hub, spokes and grousers."""
    others = HUB_FACETS + (d.wheel_spoke_count or WEB_PIECES)  # grousers join the rim segments
    return int(min(MAX_PIECES, max(12, MAX_PIECES - others)))


#: Convex sectors of a solid web (spoke count 0)
WEB_PIECES = 6
#: Segments per full circle of the tyre-edge profile, and revolve stations per rim segment: few enough
#: that each convex rim segment has under 64 vertices (sagitta 0.1 mm at a 20 mm edge radius).
TREAD_PROFILE_SEGMENTS = 32
STATIONS_PER_RIM_SEGMENT = 3


def hex_prism(center, y0: float, y1: float, apothem_m: float) -> mf.Manifold:
    """Hexagonal prism along y with flats at `apothem_m`, oriented like the hub bore's facets."""
    return mf.Manifold.hull_points(_hex_points(center, y0, apothem_m) + _hex_points(center, y1, apothem_m))


#: Chords of the axle fillet's quarter-round profile (equal angle steps; 1 = a 45 deg chamfer of leg r)
AXLE_FILLET_STEPS = 4


def axle_fillet_profile(d: Design) -> list[tuple[float, float]]:
    """(height above the spacer face, offset beyond the hub bore's flats) [m] of the axle fillet's chord
    profile, foot to top: the points at equal angles on the quarter circle of radius r tangent to the spacer
    face and the axle's flats, (r (1 - cos t), r (1 - sin t)) for t from 0 to 90 deg. The offset is a convex
    function of the height, so the fillet is a union of convex frustums (`axle_fillet_frustums`) and what lies
    outside it, within one flat's sector, is an intersection of half-spaces (`axle_fillet_planes`). Empty
    without a fillet."""
    r, n = d.bracket_axle_fillet_radius_m, AXLE_FILLET_STEPS
    if r <= 0:
        return []
    ts = [0.5 * math.pi * k / n for k in range(n + 1)]
    return [(r * (1 - math.cos(t)), r * (1 - math.sin(t))) for t in ts]


#: Facets per corner of the axle fillet's rounded offsets (60 deg: 15 deg turns, below the FEA's sharp-edge 20)
AXLE_FILLET_CORNER_FACETS = 4


def axle_corner_radius_m(d: Design) -> float:
    """Corner radius of the bracket's hex axle [m]: the axle fillet's radius (0, sharp, without a fillet). The
    fillet then sweeps round the axle's corners at the same kinks as along its flats; on sharp corners its top
    would end in a cone's apex on each corner edge, where the crawl's peak kept growing under refinement
    (fatigue SF 1.36, 1.09, 0.94, 0.80, 0.72 over levels 0-4 at r = 5 mm, FEA_VERSION 5, whose wheel load still
    moved with the mesh). The wheel's bore keeps its sharp
    corners (the axle keys it on its flats)."""
    return max(d.bracket_axle_fillet_radius_m, 0.0)


def axle_prism(d: Design, center, y0: float, y1: float) -> mf.Manifold:
    """The bracket's hex axle along y over [y0, y1]: the hub bore's hex with corners rounded by
    `axle_corner_radius_m` (AXLE_FILLET_CORNER_FACETS facets each)."""
    a, rho = hub_bore_radius_m(d), axle_corner_radius_m(d)
    return mf.Manifold.hull_points(_rounded_hex_points(center, y0, a - rho, rho)
                                   + _rounded_hex_points(center, y1, a - rho, rho))


def axle_fillet_frustums(d: Design, center, y_face: float, sign: float = 1.0, foot_m: float = 1e-4,
                         rounded: bool = True) -> list[mf.Manifold]:
    """The axle fillet as convex frustums, one per chord of `axle_fillet_profile`: the hull of the axle's
    section offset by the chord's lower offset at its lower height and the one offset by its upper offset at
    its upper height, heights measured from the face y = y_face along sign * y (the axle rises that way).
    `rounded`: offsets of the rounded axle (`axle_prism`: the hex of apothem a - rho grown by rho + e, its
    corners arcs), the bracket's fillet; else sharp hexes of apothem a + e, which contain them: the wheel's
    relief. The first frustum also reaches `foot_m` behind the face (into the spacer), so the union fuses."""
    a, rho = hub_bore_radius_m(d), axle_corner_radius_m(d)
    prof = axle_fillet_profile(d)
    out = []
    for j, ((h0, e0), (h1, e1)) in enumerate(zip(prof, prof[1:])):
        rings = [(h0, e0), (h1, e1)] + ([(-foot_m, e0)] if j == 0 else [])
        pts = [q for h, e in rings for q in (_rounded_hex_points(center, y_face + sign * h, a - rho, rho + e)
                                               if rounded else _hex_points(center, y_face + sign * h, a + e))]
        out.append(mf.Manifold.hull_points(pts))
    return out


def _rounded_hex_points(center, y: float, apothem_m: float, grow_m: float) -> list[tuple[float, float, float]]:
    """The hex of `apothem_m` grown by a disc of `grow_m`: each corner an arc of AXLE_FILLET_CORNER_FACETS facets
    from one flat's normal to the next's (a sharp corner at grow 0)."""
    if grow_m <= 0:
        return _hex_points(center, y, apothem_m)
    rc, n = apothem_m / math.cos(math.pi / HUB_FACETS), AXLE_FILLET_CORNER_FACETS
    out = []
    for k in range(HUB_FACETS):
        phi = 2 * math.pi * k / HUB_FACETS + math.pi / HUB_FACETS  # the corner, between the normals phi -+ 30 deg
        cx, cz = center[0] + rc * math.cos(phi), center[2] + rc * math.sin(phi)
        for i in range(n + 1):
            t = phi - math.pi / HUB_FACETS + 2 * math.pi / HUB_FACETS * i / n
            out.append((cx + grow_m * math.cos(t), y, cz + grow_m * math.sin(t)))
    return out


def axle_fillet_planes(d: Design, k: int, y_face: float) -> list[tuple[tuple[float, float, float], float]]:
    """(unit normal, offset) of the half-spaces normal . p >= offset outside face k (normal at 2 pi k / 6 in
    x-z) of every frustum of `axle_fillet_frustums` (axis on y through the origin, rising along +y from
    y = y_face): within hex side k's sector, the material outside the fillet is their intersection."""
    a = hub_bore_radius_m(d)
    prof = axle_fillet_profile(d)
    c, s_ = math.cos(2 * math.pi * k / HUB_FACETS), math.sin(2 * math.pi * k / HUB_FACETS)
    out = []
    for (h0, e0), (h1, e1) in zip(prof, prof[1:]):
        slope = (e1 - e0) / (h1 - h0)  # d offset / d height (<= 0)
        # c x + s z - slope y >= a + e0 - slope (y_face + h0)
        nrm = math.sqrt(1.0 + slope * slope)
        out.append(((c / nrm, -slope / nrm, s_ / nrm), (a + e0 - slope * (y_face + h0)) / nrm))
    return out


def _hex_points(center, y: float, apothem_m: float) -> list[tuple[float, float, float]]:
    r = apothem_m / math.cos(math.pi / HUB_FACETS)
    return [(center[0] + r * math.cos(a), y, center[2] + r * math.sin(a))
            for a in (2 * math.pi * k / HUB_FACETS + math.pi / HUB_FACETS for k in range(HUB_FACETS))]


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
    hub_solid = cylinder((0, -w / 2, 0), Y_AXIS, w, hub_r, hub_segments(seg))
    hub = _facet_segments(hub_solid, bore_r, HUB_FACETS, w, 1.5 * hub_r)
    for k, piece in enumerate(hub):  # the axle fillet's relief at the inner face: convex pieces stay convex
        for normal, offset in axle_fillet_planes(d, k, -w / 2):
            piece = piece.trim_by_plane(normal, offset)
        hub[k] = piece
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
    body = body - mf.Manifold.batch_boolean(  # the facets' 1 mrad overlaps stay out of the bore and its relief
        [hex_prism((0.0, 0.0, 0.0), -w, w, bore_r)] + axle_fillet_frustums(d, (0.0, 0.0, 0.0), -w / 2, foot_m=1e-3, rounded=False),
        mf.OpType.Add)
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

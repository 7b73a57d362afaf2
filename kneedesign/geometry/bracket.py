"""Knee bracket (SLS-printed PA12): flange on the KFE drive output, wheel axle, arm and shin clamp.

Shank frame of a left leg (see `layout`). Units: metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import manifold3d as mf
import numpy as np

from ..params import DRIVE_GAP_M, KFE_DRIVE_RADIUS_M, Design, arm_half_width_m, rim_inradius_m
from .layout import KneeLayout
from .mesh import Primitive, box, cylinder, to_trimesh
from .wheel import axle_fillet_frustums, axle_prism

Y_AXIS = (0.0, 1.0, 0.0)
#: the clamp ring's decomposition primitive reaches this far into the cap disc [m]
RING_OVERLAP_M = 1e-6


def bracket_solid(d: Design, lay: KneeLayout) -> tuple[mf.Manifold, list[Primitive]]:
    seg = d.mesh_segments
    t_f, r_f = d.bracket_flange_thickness_m, d.bracket_flange_radius_m
    wall = d.bracket_wall_thickness_m
    r_o = d.shin_outer_diameter_m / 2
    r_c = arm_half_width_m(d)
    wc = lay.wheel_center_m
    y_in = d.wheel_lateral_offset_m - d.wheel_width_m / 2
    y_out = d.wheel_lateral_offset_m + d.wheel_width_m / 2
    flange = cylinder((0, 0, 0), Y_AXIS, t_f, r_f, seg)
    # spacer from the flange to the wheel's inner face, then the axle through the hub and a retaining cap
    spacer = cylinder((wc[0], t_f - 1e-4, wc[2]), Y_AXIS, y_in - t_f + 1e-4, d.wheel_hub_radius_m, seg)
    axle = axle_prism(d, wc, y_in - 1e-4, y_out + 1e-4)  # the hex axle keys the wheel
    cap = cylinder((wc[0], y_out, wc[2]), Y_AXIS, wall, 0.8 * d.wheel_hub_radius_m, seg)
    # arm: hull of a slab at the lower flange and a cap disc closing the clamp top
    a = axis = lay.shin_axis
    top = lay.point_on_shin(lay.clamp_top_s_m - wall)
    clamp_cap = cylinder(top, axis, wall, r_c, seg)
    slab = box((-r_c, 0.0, -r_f), (r_c, t_f, -0.3 * r_f))
    slope = arm_top_slope(d, clamp_cap) if d.bracket_face_fillet_radius_m > 0 else 0.0
    collar = face_fillet_collar(d, slope)  # None without a face fillet: the arm stays as it was
    arm = mf.Manifold.batch_hull([slab, clamp_cap] + ([collar] if collar is not None else []))
    # the clamp ring starts exactly where the cap disc ends: an overlap of the two coincident cylinders would
    # leave 0.1 mm slivers in the surface (and tiny elements in the FEA mesh). Its primitive, used for the
    # decomposition, reaches RING_OVERLAP_M into the cap, so that it cuts the part through solid material
    # instead of touching the bore's ceiling (a face-to-face touch leaves flat slivers in the intersection)
    ring_len = d.bracket_clamp_length_m
    ring = cylinder(lay.point_on_shin(lay.clamp_top_s_m), a, ring_len, r_c, seg)
    # the axle's root fillet on the spacer face: convex stepped frustums, each an exact piece
    axle_fillet = [("convex", f) for f in axle_fillet_frustums(d, wc, y_in)]
    prims = [("convex", flange), ("convex", spacer), ("convex", axle)] + axle_fillet + [
        ("convex", cap), ("convex", arm), ("ring", ring)]
    fillets = arm_fillets(d) + face_fillets(d, slope)
    prims[-1:-1] = [("convex", wedge) for wedge, _ in fillets]  # exact pieces: part material inside the wedge
    body = mf.Manifold.batch_boolean([p for _, p in prims if all(p is not w for w, _ in fillets)]
                                     + [wedge - cove for wedge, cove in fillets], mf.OpType.Add)
    prims[-1] = ("ring", cylinder(lay.point_on_shin(lay.clamp_top_s_m - RING_OVERLAP_M), a, ring_len + RING_OVERLAP_M,
                                  r_c, seg))
    bore = cylinder(lay.point_on_shin(lay.clamp_top_s_m), a, d.bracket_clamp_length_m + 0.01, r_o, seg)
    holes = [cylinder((p[0], -0.01, p[2]), Y_AXIS, t_f + 0.02, d.bracket_bolt_diameter_m / 2, max(16, seg // 4))
             for p in lay.bolt_positions_m]
    drive = drive_cut(d)
    body = body - mf.Manifold.batch_boolean([bore, drive] + holes, mf.OpType.Add)
    pieces = [Primitive(to_trimesh(p, "knee_bracket primitive"), kind,
                        tuple(lay.shin_pivot_m) if kind == "ring" else (0.0, 0.0, 0.0),
                        tuple(a) if kind == "ring" else Y_AXIS) for kind, p in prims]
    return body, pieces


@dataclass(frozen=True)
class ArmFilletFrame:
    """The arm-flange fillet of side x > 0 in the x-z plane (the other side mirrors it) [m].

    The rolling ball (radius `radius_m`, centre `centre_m`) touches the arm's side x = r_c at
    `arm_tangent_m` and, from outside, the line of one facet of the flange's faceted rim at `foot_m`: so its
    arc runs into that facet without a crease. Usually the foot lies on the facet. Where it does not (the
    ball sits over a rim vertex), it lies on the facet's line a little short of the facet, on the arm's
    side of `gap_vertex_m`, the facet's end: the straight gap from the foot to that vertex is filled, so
    the surface runs arc, straight on, facet. `inside_m` is a point inside both flange and arm.
    """

    radius_m: float
    half_width_m: float
    centre_m: tuple[float, float]
    foot_m: tuple[float, float]
    gap_vertex_m: tuple[float, float] | None
    inside_m: tuple[float, float]

    @property
    def arm_tangent_m(self) -> tuple[float, float]:
        return self.half_width_m, self.centre_m[1]


def rim_vertex_angles_rad(segments: int) -> np.ndarray:
    """Angles atan2(z, x) of the flange rim's vertices (`mesh.cylinder` along y): 2 pi k / segments [rad]."""
    return 2 * np.pi * np.arange(segments) / segments


def arm_fillet_frame(d: Design) -> ArmFilletFrame | None:
    """The arm-flange fillet's frame (see `ArmFilletFrame`), or None without a fillet.

    For each lower facet k (outward normal n_k at mid-angle phi_k, its line at the inradius r_rim) the
    ball on x = r_c + r tangent to that line has z_k = (r_rim + r - x n_kx) / n_kz and foot c - r n_k. The
    rim is convex, so every such ball clears it, and the one that touches it is the highest (largest
    z_k) whose foot is not past its facet's far end (counter-clockwise, away from the arm): past it, the
    ball would stand over the next vertex and the next facet's ball is the one to take.
    """
    r = d.bracket_fillet_radius_m
    r_c, r_rim = arm_half_width_m(d), rim_inradius_m(d)
    if r <= 0 or r_c >= r_rim:
        return None
    n = d.mesh_segments
    half_facet = d.bracket_flange_radius_m * math.sin(math.pi / n)
    phi = rim_vertex_angles_rad(n) + math.pi / n
    phi = phi[np.sin(phi) < -1e-9]  # the lower facets: the arm hangs below the flange's centre
    x_b = r_c + r
    z = (r_rim + r - x_b * np.cos(phi)) / np.sin(phi)
    foot = np.stack([x_b - r * np.cos(phi), z - r * np.sin(phi)], axis=1)
    s = foot[:, 0] * -np.sin(phi) + foot[:, 1] * np.cos(phi)  # along the facet, counter-clockwise, 0 at its middle
    ok = s <= half_facet * (1 + 1e-9)
    k = int(np.flatnonzero(ok)[np.argmax(z[ok])])
    c, sn = math.cos(phi[k]), math.sin(phi[k])
    gap = None
    if s[k] < -half_facet * (1 + 1e-9):
        gap = (r_rim * c + half_facet * sn, r_rim * sn - half_facet * c)  # the facet's clockwise end
    inset = 0.25 * r
    inside = (r_c - inset, -math.sqrt((r_rim - inset) ** 2 - (r_c - inset) ** 2))
    return ArmFilletFrame(r, r_c, (x_b, float(z[k])), (float(foot[k, 0]), float(foot[k, 1])), gap, inside)


def arm_fillets(d: Design) -> list[tuple[mf.Manifold, mf.Manifold]]:
    """(wedge, cove) pieces of the fillet where the arm's flat sides (x = +-r_c) meet the flange rim.

    The fillet is the wedges minus the cove, convex prisms along y over the flange thickness: the wedge is
    the triangle of the ball's two tangent points and a point inside both flange and arm, the cove the ball's
    sector (`_arm_fillet_cove`); where the ball stands over a rim vertex a second wedge fills the gap from its
    foot to the vertex (`ArmFilletFrame`; the cove does not reach it). Each wedge is an exact decomposition
    piece: the part's material inside it is the wedge less the lens the cove takes from it (a small excess).
    """
    frame = arm_fillet_frame(d)
    if frame is None:
        return []
    t_f, seg = d.bracket_flange_thickness_m, d.mesh_segments
    out = []
    for sx in (1.0, -1.0):
        cove = _arm_fillet_cove(frame, sx, -1e-3, t_f + 1e-3, seg)
        out += [(wedge, cove) for wedge in _arm_fillet_wedges(frame, sx, 0.0, t_f)]
    return out


def _arm_fillet_cove(frame: ArmFilletFrame, sx: float, y0: float, y1: float, segments: int) -> mf.Manifold:
    """The cove of `arm_fillets` on side sx (+-1) as a prism over y in [y0, y1]: the ball's sector from the
    arm tangent point to the foot, its arc a polygon through both (steps of at most 2 pi / segments). A
    polygon of the whole ball would meet the arm's side or the facet with one of its chords a sagitta apart
    and parallel (1.4 mm fillet, 32 facets: 7 um over 0.27 mm), a sliver that tetgen fills with tiny elements."""
    (x_c, z_c), r = frame.centre_m, frame.radius_m
    a_foot = math.atan2(frame.foot_m[1] - z_c, frame.foot_m[0] - x_c)
    steps = max(1, math.ceil((math.pi - a_foot) / (2 * math.pi / segments) - 1e-9))
    arc = [(x_c + r * math.cos(a), z_c + r * math.sin(a)) for a in np.linspace(a_foot, math.pi, steps + 1)]
    arc[0], arc[-1] = frame.foot_m, frame.arm_tangent_m  # exactly the wedge's corners
    return mf.Manifold.hull_points([(sx * x, y, z) for x, z in [frame.centre_m, *arc] for y in (y0, y1)])


def _arm_fillet_wedges(frame: ArmFilletFrame, sx: float, y0: float, y1: float) -> list[mf.Manifold]:
    """The wedges of `arm_fillets` on side sx (+-1) as prisms over y in [y0, y1]: the triangle of the ball's
    tangent points and the inside point, and where the ball stands over a vertex the gap triangle (foot,
    vertex, inside point)."""
    tris = [[frame.arm_tangent_m, frame.foot_m, frame.inside_m]]
    if frame.gap_vertex_m is not None:
        tris.append([frame.foot_m, frame.gap_vertex_m, frame.inside_m])
    return [mf.Manifold.hull_points([(sx * x, y, z) for x, z in tri for y in (y0, y1)]) for tri in tris]


#: how far the drive's clearance cut reaches behind the drive face (y < 0) [m]: past anything the arm holds there
DRIVE_CUT_DEPTH_M = 0.3


def drive_cut(d: Design) -> mf.Manifold:
    """The drive's clearance cut: a cylinder of the drive housing's radius plus the gap behind the drive face
    (y < 0), its rim where it meets the face rounded by `bracket_drive_fillet_radius_m` (a quarter circle revolved
    about the drive axis, a quarter of `mesh_segments` facets along it): the arm reaches behind the flange beside
    the drive, and without the fillet its side meets the face at a sharp 90 deg re-entrant edge."""
    seg = d.mesh_segments
    r_cut = KFE_DRIVE_RADIUS_M + DRIVE_GAP_M
    rho = d.bracket_drive_fillet_radius_m
    if rho <= 0:
        return cylinder((0, -DRIVE_CUT_DEPTH_M, 0), Y_AXIS, DRIVE_CUT_DEPTH_M, r_cut, seg)
    n = drive_fillet_arc_segments(d)
    th = np.linspace(0.0, math.pi / 2, n + 1)
    arc = [(r_cut - rho + rho * math.cos(t), -rho + rho * math.sin(t)) for t in th]
    profile = [(0.0, -DRIVE_CUT_DEPTH_M), (r_cut, -DRIVE_CUT_DEPTH_M)] + arc + [(0.0, 0.0)]
    # revolve about the section's y axis (which becomes z), then turn z onto the drive axis y
    return mf.Manifold.revolve(mf.CrossSection([profile]), seg).rotate((-90.0, 0.0, 0.0))


def drive_fillet_arc_segments(d: Design) -> int:
    """Facets along the drive-face fillet's quarter circle."""
    return max(2, d.mesh_segments // 4)


def drive_fillet_torus(d: Design) -> tuple[tuple, tuple, float, float, int, int] | None:
    """The drive-face fillet as (tube-circle centre on the axis, axis, major radius, tube radius, segments, arc
    segments) [m], the quarter r >= major, y >= -tube radius of that torus (`fea.Torus`); None without one."""
    rho = d.bracket_drive_fillet_radius_m
    if rho <= 0:
        return None
    return ((0.0, -rho, 0.0), Y_AXIS, KFE_DRIVE_RADIUS_M + DRIVE_GAP_M - rho, rho, d.mesh_segments,
            drive_fillet_arc_segments(d))


def bracket_cylinders(d: Design, lay: KneeLayout) -> list[tuple[tuple, tuple, float, int, float]]:
    """The true concave cylindrical faces of `bracket_solid` (bores, bolt holes, fillet coves) as (axis point,
    axis, radius, segments, half length), the axis point at mid-length [m]: what the faceted primitives stand
    for (the FEA refines onto them)."""
    seg = d.mesh_segments
    t_f = d.bracket_flange_thickness_m
    a = tuple(float(x) for x in lay.shin_axis)

    def on_shin(s_m: float) -> tuple:
        return tuple(float(x) for x in lay.point_on_shin(s_m))

    top = lay.clamp_top_s_m
    # concave faces only: a convex faceted face's polygon corners relieve stress; a concave one's raise it
    out = [(on_shin(top + d.bracket_clamp_length_m / 2), a, d.shin_outer_diameter_m / 2, seg,
            d.bracket_clamp_length_m / 2),
           # the drive cut's wall, short of its fillet (`drive_fillet_torus`)
           ((0.0, -(DRIVE_CUT_DEPTH_M + d.bracket_drive_fillet_radius_m) / 2, 0.0), Y_AXIS,
            KFE_DRIVE_RADIUS_M + DRIVE_GAP_M, seg, (DRIVE_CUT_DEPTH_M - d.bracket_drive_fillet_radius_m) / 2)]
    out += [((float(p[0]), t_f / 2, float(p[2])), Y_AXIS, d.bracket_bolt_diameter_m / 2, max(16, seg // 4), t_f / 2)
            for p in lay.bolt_positions_m]
    return out + fillet_cylinders(d) + face_fillet_cylinders(d)


def fillet_cylinders(d: Design) -> list[tuple[tuple, tuple, float, int, float]]:
    """The coves of `arm_fillets` as (axis point, axis, radius, segments, half length) [m]."""
    frame = arm_fillet_frame(d)
    if frame is None:
        return []
    x_b, z_b = frame.centre_m
    t_f = d.bracket_flange_thickness_m
    return [((sx * x_b, t_f / 2, z_b), Y_AXIS, frame.radius_m, d.mesh_segments, t_f / 2) for sx in (1.0, -1.0)]


#: the face fillet's collar: the arm rises straight-sided from the flange face this many fillet radii, so the
#: cove's tangent line is the collar's top edge (a taller collar leaves a narrow strip of side between them,
#: whose thin facets tetgen meshes with sliver tets: on the 8 mm wall at 1.25 r the blocked-foot peak sat on
#: such slivers, 39 -> 56 -> 131 -> 218 MPa over levels 0-3; at 1.0 r it settles, 26.8 -> 27.2 -> 27.6)
FACE_COLLAR_RADII = 1.0


def arm_top_slope(d: Design, clamp_cap: mf.Manifold) -> float:
    """dz/dy of the arm's upper hull face where it leaves the flange's outer face (y = t_f, z = -0.3 r_f):
    the steepest-rising line from that edge to the vertices of the arm's clamp cap (`bracket_solid`)
    outboard of the face [-]."""
    t_f, z_t = d.bracket_flange_thickness_m, -0.3 * d.bracket_flange_radius_m
    p = np.asarray(clamp_cap.to_mesh().vert_properties, float)[:, :3]
    p = p[p[:, 1] > t_f + 1e-9]
    return float(np.max((p[:, 2] - z_t) / (p[:, 1] - t_f))) if len(p) else -math.inf


def _face_fillet_span(d: Design) -> tuple[float, float, float, float, float] | None:
    """(r, r_c, t_f, z_lo, z_t) of the face fillet, or None without one: it runs along the concave edges
    x = +-r_c, y = t_f (the arm's sides rising from the flange's outer face) from z_lo, where the ledge
    beside the arm ends (the rim, or the arm-flange fillet's tangent point on the arm's side), up to the
    arm's upper face at z_t = -0.3 r_f."""
    r = d.bracket_face_fillet_radius_m
    if r <= 0:
        return None
    r_c, r_rim = arm_half_width_m(d), rim_inradius_m(d)
    frame = arm_fillet_frame(d)
    z_lo = frame.centre_m[1] if frame is not None else -math.sqrt(max(r_rim ** 2 - r_c ** 2, 0.0))
    return r, r_c, d.bracket_flange_thickness_m, z_lo, -0.3 * d.bracket_flange_radius_m


def face_fillet_collar(d: Design, top_slope: float) -> mf.Manifold | None:
    """The straight-sided collar the arm gets with a face fillet (None without one): the arm's sides are
    hull facets leaning inward above the flange face (toward the clamp cap); over the collar, y in
    [t_f, t_f + FACE_COLLAR_RADII r], they are the planes x = +-r_c, so the fillet meets a true 90 deg edge.
    Its top follows the arm's upper face (`arm_top_slope`), so that face stays as it was."""
    span = _face_fillet_span(d)
    if span is None:
        return None
    r, r_c, t_f, _, z_t = span
    h = FACE_COLLAR_RADII * r
    z_bot = -d.bracket_flange_radius_m
    pts = [(sx * r_c, y, z) for sx in (1.0, -1.0) for y, z in
           ((t_f, z_bot), (t_f, z_t), (t_f + h, z_bot), (t_f + h, z_t + top_slope * h))]
    return mf.Manifold.hull_points(pts)


def face_fillets(d: Design, top_slope: float) -> list[tuple[mf.Manifold, mf.Manifold]]:
    """(wedge, cut) pieces of the fillet along the concave edges x = +-r_c, y = t_f, where the arm's sides
    rise from the flange's outer face (see `_face_fillet_span`); the fillet is wedge minus cut.

    The wedge is the prism along z of the triangle of the ball's tangent points (r_c + r, t_f) and
    (r_c, t_f + r) and a point inside both flange and arm, clipped to the flange disc's outline (the ledge
    is narrower than r near the rim) and below the arm's upper face (slope `top_slope` = dz/dy, see
    `arm_top_slope`): intersections of convex solids, so each wedge is convex and an exact decomposition
    piece. With the arm-flange fillet the ledge reaches past the disc to that fillet's cove: a second wedge
    is clipped to that fillet's wedge, its cut also taking that cove (extended outboard), so the face fillet
    runs down to the cove's tangent point on the arm's side."""
    span = _face_fillet_span(d)
    if span is None:
        return []
    r, r_c, t_f, _, z_t = span
    seg, r_f = d.mesh_segments, d.bracket_flange_radius_m
    inset = 0.25 * r
    z0, z1 = -r_f - 1e-3, z_t + inset
    disc = cylinder((0, t_f - 2 * inset, 0), Y_AXIS, 2 * inset + 2 * r, r_f, seg)  # the flange's own polygon
    norm = math.hypot(top_slope, 1.0)
    first = arm_fillet_frame(d)
    out = []
    for sx in (1.0, -1.0):
        tri = [(r_c + r, t_f), (r_c, t_f + r), (r_c - inset, t_f - inset)]
        wedge = mf.Manifold.hull_points([(sx * x, y, z) for x, y in tri for z in (z0, z1)])
        # keep z - z_t <= slope (y - t_f): below the arm's upper face
        wedge = wedge.trim_by_plane((0.0, top_slope / norm, -1.0 / norm), (top_slope * t_f - z_t) / norm)
        cove = cylinder((sx * (r_c + r), t_f + r, z0 - 1e-3), (0.0, 0.0, 1.0), z1 - z0 + 2e-3, r, seg)
        out.append((wedge ^ disc, cove))
        if first is not None:
            cut = cove + _arm_fillet_cove(first, sx, t_f - 3 * inset, t_f + 3 * r, seg)
            out += [(wedge ^ ledge, cut) for ledge in _arm_fillet_wedges(first, sx, t_f - 2 * inset, t_f + 2 * r)]
    return out


def face_fillet_cylinders(d: Design) -> list[tuple[tuple, tuple, float, int, float]]:
    """The coves of `face_fillets` as (axis point, axis, radius, segments, half length) [m]: axes along z,
    over the edge from z_lo to z_t; with the arm-flange fillet also its cove's extension over y in
    [t_f, t_f + 2 r], which cuts the face fillet's ledge piece."""
    span = _face_fillet_span(d)
    if span is None:
        return []
    r, r_c, t_f, z_lo, z_t = span
    out = [((sx * (r_c + r), t_f + r, (z_lo + z_t) / 2), (0.0, 0.0, 1.0), r, d.mesh_segments, (z_t - z_lo) / 2)
           for sx in (1.0, -1.0)]
    first = arm_fillet_frame(d)
    if first is not None:  # the arm-flange fillet's cove, extended outboard through the face fillet's ledge piece
        x_b, z_b = first.centre_m
        out += [((sx * x_b, t_f + r, z_b), Y_AXIS, first.radius_m, d.mesh_segments, r) for sx in (1.0, -1.0)]
    return out

"""The arm-flange fillet (`bracket_fillet_radius_m`): validated range, watertight part, exact hulls (on the first
print's 4 mm arm, `paper_first_print`)."""

import numpy as np
import pytest
import trimesh

from kneedesign.errors import ParameterError
from kneedesign.params import load_design


@pytest.fixture(scope="module")
def brackets():
    from kneedesign.geometry.assembly import build_parts

    return {r: build_parts(load_design("paper_first_print", overrides={"bracket_fillet_radius_m": r}))["knee_bracket"]
            for r in (0.0, 0.004)}


def test_fillet_radius_is_validated_against_the_arm():
    load_design("paper_first_print", overrides={"bracket_fillet_radius_m": 0.004})
    with pytest.raises(ParameterError, match=r"bracket_fillet_radius_m=0\.005 is out of range: valid \[0, 0\.00418"):
        load_design("paper_first_print", overrides={"bracket_fillet_radius_m": 0.005})  # the ball would end below the arm's side
    with pytest.raises(ParameterError, match=r"bracket_fillet_radius_m=-0\.001 is out of range"):
        load_design("paper_first_print", overrides={"bracket_fillet_radius_m": -0.001})


def _rim_polygon(d):
    from kneedesign.geometry.bracket import rim_vertex_angles_rad

    a = rim_vertex_angles_rad(d.mesh_segments)
    return d.bracket_flange_radius_m * np.stack([np.cos(a), np.sin(a)], axis=1)


def _distance_to_polygon(p, poly):
    a, b = poly, np.roll(poly, -1, axis=0)
    t = np.clip(np.einsum("ij,ij->i", p - a, b - a) / np.einsum("ij,ij->i", b - a, b - a), 0.0, 1.0)
    return float(np.min(np.linalg.norm(p - (a + t[:, None] * (b - a)), axis=1)))


def test_rim_vertices_are_where_the_flange_mesh_has_them():
    from kneedesign.geometry.bracket import Y_AXIS, rim_vertex_angles_rad
    from kneedesign.geometry.mesh import cylinder

    for n in (16, 30, 32, 96):
        v = np.asarray(cylinder((0, 0, 0), Y_AXIS, 1.0, 1.0, n).to_mesh().vert_properties)[:, :3]
        got = np.sort(np.unique(np.round(np.mod(np.arctan2(v[:, 2], v[:, 0]), 2 * np.pi), 6)))
        assert np.allclose(got, rim_vertex_angles_rad(n), atol=1e-5)


def test_fillet_ball_runs_into_a_rim_facet_without_a_crease():
    """Over walls, radii and facetings the ball touches the arm's side and the line of a rim facet, clears the
    rim, and either touches the facet itself or (over a vertex) meets the facet's line short of that vertex,
    which the gap piece reaches straight on: in both cases the arc leaves tangent to what follows it."""
    from kneedesign.geometry.bracket import arm_fillet_frame

    gaps = touching = 0
    for n in (16, 32, 48):
        for wall in np.arange(0.006, 0.0161, 0.0005):
            for r in np.arange(0.001, 0.008, 0.0005):
                try:
                    d = load_design("paper", overrides={"bracket_wall_thickness_m": float(wall),
                                                        "bracket_fillet_radius_m": float(r), "mesh_segments": n})
                except ParameterError:
                    continue
                f = arm_fillet_frame(d)
                c, foot, poly = np.array(f.centre_m), np.array(f.foot_m), _rim_polygon(d)
                normal = (c - foot) / r
                assert np.linalg.norm(c - foot) == pytest.approx(r, rel=1e-12)
                assert c[0] == pytest.approx(f.half_width_m + r, rel=1e-12)  # on the arm's side
                rim_in = d.bracket_flange_radius_m * np.cos(np.pi / n)
                assert foot @ normal == pytest.approx(rim_in, rel=1e-12)  # on a facet's line ...
                mids = np.arctan2(poly[:, 1] + np.roll(poly[:, 1], -1), poly[:, 0] + np.roll(poly[:, 0], -1))
                assert np.min(np.abs(np.angle(np.exp(1j * (mids - np.arctan2(*normal[::-1])))))) < 1e-9  # ... its own
                clearance = _distance_to_polygon(c, poly)
                assert clearance >= r * (1 - 1e-9)
                if f.gap_vertex_m is None:
                    touching += 1
                    assert clearance == pytest.approx(r, rel=1e-9)
                else:
                    gaps += 1
                    v = np.array(f.gap_vertex_m)
                    assert np.min(np.linalg.norm(poly - v, axis=1)) < 1e-12  # a rim vertex
                    assert (v - foot) @ normal == pytest.approx(0.0, abs=1e-12)  # straight on along the tangent
                    assert (v - foot) @ np.array([-normal[1], normal[0]]) > 0  # away from the arm
    assert gaps > 10 and touching > 100


def test_filleted_bracket_is_watertight_and_adds_the_fillet_area(brackets):
    """The fillet adds the region between the arm's side, the rim and the arc: the polygon (centre, arm
    tangent point, arm-rim corner, the rim vertices up to the foot, foot) less the ball's sector. The cove
    is a polygon inscribed in the ball, which adds (2 pi / n)^2 / 6 of the sector's area at most."""
    from kneedesign.geometry.bracket import arm_fillet_frame

    sharp, filleted = brackets[0.0].mesh, brackets[0.004].mesh
    assert filleted.is_watertight and filleted.is_winding_consistent and filleted.volume > 0
    d = load_design("paper_first_print", overrides={"bracket_fillet_radius_m": 0.004})
    f, poly = arm_fillet_frame(d), _rim_polygon(d)
    c, tangent, foot, r = np.array(f.centre_m), np.array(f.arm_tangent_m), np.array(f.foot_m), f.radius_m
    i = next(i for i in range(len(poly)) if poly[i, 1] < 0 and (poly[i, 0] - f.half_width_m)
             * (poly[(i + 1) % len(poly), 0] - f.half_width_m) <= 0)
    a, b = poly[i], poly[(i + 1) % len(poly)]
    corner = a + (f.half_width_m - a[0]) / (b[0] - a[0]) * (b - a)
    angle = np.arctan2(poly[:, 1], poly[:, 0])
    between = poly[(angle > np.arctan2(corner[1], corner[0])) & (angle < np.arctan2(foot[1], foot[0]))]
    ring = np.array([c, tangent, corner, *between, foot])
    shoelace = 0.5 * abs(ring[:, 0] @ np.roll(ring[:, 1], -1) - ring[:, 1] @ np.roll(ring[:, 0], -1))
    sector = r * r * np.arccos((tangent - c) @ (foot - c) / r ** 2) / 2
    area = shoelace - sector
    facets = (2 * np.pi / d.mesh_segments) ** 2 / 6 * sector
    added = (filleted.volume - sharp.volume) / (2 * d.bracket_flange_thickness_m)
    assert area < added <= area + facets * 1.05


def test_fillet_over_a_rim_vertex_builds_and_gets_exact_hulls():
    """A ball over a rim vertex (wall 11 mm, 3.5 mm fillet, 32 facets) adds its gap piece: the part is
    watertight and its hulls stay exact."""
    from kneedesign.decompose.hulls import convex_decomposition
    from kneedesign.geometry.assembly import build_parts
    from kneedesign.geometry.bracket import arm_fillet_frame

    d = load_design("paper", overrides={"bracket_wall_thickness_m": 0.011, "bracket_fillet_radius_m": 0.0035,
                                        "bracket_face_fillet_radius_m": 0.0, "mesh_segments": 32})
    assert arm_fillet_frame(d).gap_vertex_m is not None
    part = build_parts(d)["knee_bracket"]
    assert part.mesh.is_watertight and part.mesh.is_winding_consistent
    result = convex_decomposition(part.mesh, "knee_bracket", list(part.primitives), use_cache=False)
    assert result.method == "exact" and result.excess_volume_ratio <= 0.05
    _assert_hulls_cover(part.mesh, result.hulls)


def test_filleted_bracket_gets_exact_hulls_within_5_percent(brackets):
    from kneedesign.decompose.hulls import convex_decomposition

    part = brackets[0.004]
    result = convex_decomposition(part.mesh, "knee_bracket", list(part.primitives), use_cache=False)
    assert result.method == "exact"
    assert result.excess_volume_ratio <= 0.05
    _assert_hulls_cover(part.mesh, result.hulls)


def _assert_hulls_cover(mesh, hulls, keep=None):
    """Points just inside the part's surface (those `keep` selects) are inside some hull."""
    pts, faces = trimesh.sample.sample_surface(mesh, 4000, seed=0)
    pts = pts - 1e-5 * mesh.face_normals[faces]
    if keep is not None:
        pts = pts[keep(pts)]
    inside = np.zeros(len(pts), bool)
    for h in hulls:
        inside |= np.all(np.einsum("pfk,fk->pf", pts[:, None, :] - h.triangles_center[None], h.face_normals)
                         <= 1e-9, axis=1)  # a convex hull: behind every face plane
    assert inside.all()


# --- the face fillet (`bracket_face_fillet_radius_m`): where the arm's sides rise from the flange's outer face
@pytest.fixture(scope="module")
def face_filleted():
    from kneedesign.geometry.assembly import build_parts

    d = load_design("paper", overrides={"bracket_face_fillet_radius_m": 0.002})
    return d, build_parts(d)["knee_bracket"]


def test_face_fillet_radius_is_validated_against_the_ledge():
    load_design("paper", overrides={"bracket_face_fillet_radius_m": 0.006})
    narrow = {"bracket_flange_radius_m": 0.027, "bracket_bolt_circle_radius_m": 0.02,  # 1.2 mm ledge beside the arm
              "bracket_wall_thickness_m": 0.012, "bracket_fillet_radius_m": 0.0014}  # of a 12 mm wall
    load_design("paper", overrides={**narrow, "bracket_face_fillet_radius_m": 0.0012})
    with pytest.raises(ParameterError, match=r"bracket_face_fillet_radius_m=0\.002 is out of range: valid \[0, 0\.00124"
                                             r"\d*\] m \(the ledge beside the arm"):
        load_design("paper", overrides={**narrow, "bracket_face_fillet_radius_m": 0.002})
    with pytest.raises(ParameterError, match=r"bracket_face_fillet_radius_m=-0\.001 is out of range: valid \[0, 0\.006\] m"):
        load_design("paper", overrides={"bracket_face_fillet_radius_m": -0.001})


def test_the_face_fillet_is_in_every_knee_designs_hash_and_the_first_print_has_none():
    """Its default (3 mm: the shipped bracket) is not the geometry it was added with (none), so it is not quiet:
    a design that differs from another only by it must not share its hash (and cache). The first print pins 0."""
    name = "bracket_face_fillet_radius_m"
    d, first = load_design("paper"), load_design("paper_first_print")
    assert (getattr(d, name), getattr(first, name)) == (0.003, 0.0)
    assert name in d.hashed_dict() and name in first.hashed_dict() and name in d.as_dict()
    assert load_design("paper", overrides={name: 0.0}).hash != d.hash


def test_the_axle_parameters_are_in_every_knee_designs_hash_and_the_first_print_keeps_its_axle():
    """Their defaults (0.635, 3.3 mm: the shipped bracket) are not the geometry they were added to, so they are
    no longer quiet: a design file written before them (the 0.5 sharp hex) must not share a hash with today's
    default axle. The first print pins the old axle."""
    d, first = load_design("paper"), load_design("paper_first_print")
    for name, shipped, old in (("bracket_axle_flats_ratio", 0.635, 0.5), ("bracket_axle_fillet_radius_m", 0.0033, 0.0)):
        assert (getattr(d, name), getattr(first, name)) == (shipped, old)
        assert name in d.hashed_dict() and name in first.hashed_dict() and name in d.as_dict()


def test_face_filleted_bracket_is_watertight_and_rounds_the_edge(face_filleted):
    """The sharp edges x = +-r_c, y = t_f (a 76 deg turn on the shipped arm, whose sides lean inward above the
    flange face) are gone: no concave surface edge turning more than 20 deg lies along them."""
    from kneedesign.geometry.assembly import build_parts

    d, part = face_filleted
    m = part.mesh
    assert m.is_watertight and m.is_winding_consistent and m.volume > 0
    r_c = d.shin_outer_diameter_m / 2 + d.bracket_wall_thickness_m
    t_f = d.bracket_flange_thickness_m

    def sharp_along_edge(mesh):
        sharp = (~mesh.face_adjacency_convex) & (mesh.face_adjacency_angles > np.radians(20))
        e = mesh.vertices[mesh.face_adjacency_edges[sharp]]
        on = np.all((np.abs(np.abs(e[..., 0]) - r_c) < 1e-6) & (np.abs(e[..., 1] - t_f) < 1e-6), axis=1)
        return float(np.linalg.norm(e[on, 1] - e[on, 0], axis=1).sum())

    sharp = load_design("paper", overrides={"bracket_face_fillet_radius_m": 0.0})
    assert sharp_along_edge(build_parts(sharp)["knee_bracket"].mesh) > 0.04  # both sides, sharp
    assert sharp_along_edge(m) == 0.0


def test_face_filleted_bracket_gets_exact_hulls_within_5_percent(face_filleted):
    from kneedesign.decompose.hulls import convex_decomposition

    _, part = face_filleted
    result = convex_decomposition(part.mesh, "knee_bracket", list(part.primitives), use_cache=False)
    assert result.method == "exact"
    assert result.excess_volume_ratio <= 0.05
    _assert_hulls_cover(part.mesh, result.hulls)


def test_face_fillet_coves_are_refinement_surfaces():
    from kneedesign.geometry.bracket import bracket_cylinders
    from kneedesign.geometry.layout import knee_layout

    d = load_design("paper", overrides={"bracket_face_fillet_radius_m": 0.002})
    sharp = load_design("paper", overrides={"bracket_face_fillet_radius_m": 0.0})
    added = bracket_cylinders(d, knee_layout(d))[len(bracket_cylinders(sharp, knee_layout(sharp))):]
    extra, extended = added[:2], added[2:]
    # the arm-flange fillet's coves continue outboard of the flange face through the face fillet's ledge pieces
    assert [(a, r, round(c[1] - h, 9), round(c[1] + h, 9)) for c, a, r, n, h in extended] == \
        [((0.0, 1.0, 0.0), d.bracket_fillet_radius_m, d.bracket_flange_thickness_m,
          round(d.bracket_flange_thickness_m + 0.004, 9))] * 2
    r_c = d.shin_outer_diameter_m / 2 + d.bracket_wall_thickness_m
    assert [(round(c[0], 6), round(c[1], 6)) for c, a, r, n, h in extra] == \
        [(round(r_c + 0.002, 6), round(d.bracket_flange_thickness_m + 0.002, 6)),
         (round(-r_c - 0.002, 6), round(d.bracket_flange_thickness_m + 0.002, 6))]
    # ... up to where the arm's upper face leaves the flange face (z = -0.3 r_f)
    assert all(a == (0.0, 0.0, 1.0) and r == 0.002 and c[2] - h < -0.035
               and c[2] + h == pytest.approx(-0.3 * d.bracket_flange_radius_m) for c, a, r, n, h in extra)


# --- the axle fillet (`bracket_axle_fillet_radius_m`): where the hex axle rises from the spacer face, the wheel's
# hub bore relieved to match
AXLE_R = 0.004
#: the axle these tests fillet: the first print's 0.5 hex (its apothem is half the hub radius)
SHARP_HEX = {"bracket_axle_flats_ratio": 0.5, "bracket_axle_fillet_radius_m": 0.0}


def _hex(**overrides):
    """The paper design on the first print's 0.5 hex, with `overrides`."""
    return load_design("paper", overrides={**SHARP_HEX, **overrides})


@pytest.fixture(scope="module")
def axle_filleted():
    from kneedesign.geometry.assembly import assemble

    return {r: assemble(_hex(bracket_axle_fillet_radius_m=r)) for r in (0.0, AXLE_R)}


def test_axle_fillet_radius_is_validated_against_the_hub_wall():
    _hex(bracket_axle_fillet_radius_m=0.007)
    # 25 mm hub (12 facets at the coarsest faceting, 16 segments), 12.5 mm apothem:
    # ((25 cos(pi / 12) - 0.8) cos 30 deg - 12.5) mm, whatever mesh_segments (the FEA meshes at 32)
    for seg in (96, 32):
        with pytest.raises(ParameterError, match=r"^bracket_axle_fillet_radius_m=0\.008 is out of range: valid \[0, "
                                                 r"0\.00772\] m \(its foot must leave the hub an SLS wall"):
            _hex(bracket_axle_fillet_radius_m=0.008, mesh_segments=seg)
    with pytest.raises(ParameterError, match=r"^bracket_axle_fillet_radius_m=0\.004 is out of range: valid \[0, "
                                             r"0\.003\] m .*half the\s+wheel width less half the web"):
        _hex(wheel_width_m=0.014, wheel_tread_edge_radius_m=0.005, bracket_axle_fillet_radius_m=0.004)
    with pytest.raises(ParameterError, match=r"^bracket_axle_fillet_radius_m=-0\.001 is out of range: valid \[0, 0\.01\] m"):
        _hex(bracket_axle_fillet_radius_m=-0.001)


#: the area a faceted round corner adds per grow^2 at the six corners of a grown hex (pi in the limit)
def _corner_area(m: int) -> float:
    return 3 * m * np.sin(np.pi / (3 * m))


def _frustum_volume(d, rounded: bool) -> float:
    """The fillet's volume from its chord profile: over each chord the ring between the axle's section and its
    offset by e(h), e linear in h, has an area quadratic in h (Simpson is exact). Sharp offsets of the hex of
    apothem a (the wheel's relief): 4 sqrt 3 a e + 2 sqrt 3 e^2; rounded ones of the rounded axle (the hex of
    apothem a - rho grown by rho + e, m facets per corner: the bracket's fillet): 4 sqrt 3 (a - rho) e
    + c ((rho + e)^2 - rho^2), c = `_corner_area`(m)."""
    from kneedesign.geometry.wheel import (AXLE_FILLET_CORNER_FACETS, axle_corner_radius_m, axle_fillet_profile,
                                           hub_bore_radius_m)

    a, rho, c = hub_bore_radius_m(d), axle_corner_radius_m(d), _corner_area(AXLE_FILLET_CORNER_FACETS)

    def ring(e):
        if rounded:
            return 4 * np.sqrt(3) * (a - rho) * e + c * ((rho + e) ** 2 - rho ** 2)
        return 4 * np.sqrt(3) * a * e + 2 * np.sqrt(3) * e ** 2

    prof = axle_fillet_profile(d)
    return sum((h1 - h0) / 6 * (ring(e0) + 4 * ring((e0 + e1) / 2) + ring(e1)) for (h0, e0), (h1, e1) in zip(prof, prof[1:]))


def test_axle_fillet_adds_to_the_bracket_what_the_wheel_gives_up(axle_filleted):
    """The bracket gains the fillet and loses the axle's rounded corners through the wheel (the retaining cap
    and the spacer fill them beyond its faces); the wheel gives up the relief."""
    from kneedesign.geometry.wheel import AXLE_FILLET_CORNER_FACETS, axle_corner_radius_m

    sharp, filleted = (axle_filleted[r].parts for r in (0.0, AXLE_R))
    d = _hex(bracket_axle_fillet_radius_m=AXLE_R)
    # the true quarter round (offset e(h) = r - sqrt(r^2 - (r - h)^2) of the sharp hex): its chords cut across
    # the cove, so they add some 10 % at 4 steps
    a, r = 0.5 * d.wheel_hub_radius_m, AXLE_R
    true = 4 * np.sqrt(3) * a * r ** 2 * (1 - np.pi / 4) + 2 * np.sqrt(3) * r ** 3 * (5 / 3 - np.pi / 2)
    assert true < _frustum_volume(d, False) < 1.12 * true
    corners = (2 * np.sqrt(3) - _corner_area(AXLE_FILLET_CORNER_FACETS)) * axle_corner_radius_m(d) ** 2 * d.wheel_width_m
    for name, change in (("knee_bracket", _frustum_volume(d, True) - corners),
                         ("knee_wheel", -_frustum_volume(d, False))):
        m = filleted[name].mesh
        assert m.is_watertight and m.is_winding_consistent and m.volume > 0
        assert m.volume - sharp[name].mesh.volume == pytest.approx(change, rel=1e-5)


def test_axle_fillet_rounds_the_axle_root(axle_filleted):
    """The 90 deg concave edge where the axle's flats meet the spacer face is gone: no concave edge at the axle's
    root turns more than the chords' step (90 deg / AXLE_FILLET_STEPS, half a step at each end)."""
    from kneedesign.geometry.layout import knee_layout
    from kneedesign.geometry.wheel import AXLE_FILLET_STEPS

    for r, worst in ((0.0, 90.0), (AXLE_R, 90.0 / AXLE_FILLET_STEPS)):
        d = _hex(bracket_axle_fillet_radius_m=r)
        wc = np.asarray(knee_layout(d).wheel_center_m)
        y_in = d.wheel_lateral_offset_m - d.wheel_width_m / 2
        m = axle_filleted[r].parts["knee_bracket"].mesh
        concave = ~m.face_adjacency_convex
        e = m.vertices[m.face_adjacency_edges[concave]]
        rho = np.hypot(e[..., 0] - wc[0], e[..., 2] - wc[2])
        near = np.all((rho < 0.5 * d.wheel_hub_radius_m / np.cos(np.pi / 6) + r + 1e-6)
                      & (e[..., 1] > y_in - 1e-6) & (e[..., 1] < y_in + r + 1e-6), axis=1)
        assert np.degrees(m.face_adjacency_angles[concave][near].max()) == pytest.approx(worst, abs=0.5)


def test_axle_filleted_wheel_and_bracket_do_not_interfere(axle_filleted):
    from kneedesign.geometry.assembly import interferences

    asm = axle_filleted[AXLE_R]
    assert interferences(asm) == []
    assert (asm.solids["knee_wheel"][0] ^ asm.solids["knee_bracket"][0]).volume() < 1e-11  # 0.01 mm^3: they touch


@pytest.mark.parametrize("name", ["knee_bracket", "knee_wheel"])
def test_axle_filleted_parts_get_exact_hulls_within_5_percent(axle_filleted, name):
    from kneedesign.decompose.hulls import convex_decomposition

    from kneedesign.geometry.layout import knee_layout

    d = _hex(bracket_axle_fillet_radius_m=AXLE_R)
    wc = np.asarray(knee_layout(d).wheel_center_m)
    part = axle_filleted[AXLE_R].parts[name]
    result = convex_decomposition(part.mesh, name, list(part.primitives), use_cache=False)
    assert result.method == "exact"
    assert result.excess_volume_ratio <= 0.05
    # the hub and the axle (the wheel's rounded tyre edges leave a few points 1e-5 inside outside the rim's hulls,
    # with or without the fillet)
    _assert_hulls_cover(part.mesh, result.hulls,
                        lambda p: np.hypot(p[:, 0] - wc[0], p[:, 2] - wc[2]) < 1.2 * d.wheel_hub_radius_m)


def test_axle_flats_ratio_is_validated_against_the_cap():
    load_design("paper", overrides={"bracket_axle_flats_ratio": 0.67})
    with pytest.raises(ParameterError, match=r"^bracket_axle_flats_ratio=0\.7 is out of range: valid \[0\.3, 0\.6795\] "
                                             r"\(the hex's corners must stay inside the axle's retaining cap"):
        load_design("paper", overrides={"bracket_axle_flats_ratio": 0.7})
    # a wider hex leaves less hub wall for the fillet: ((25 cos(pi / 12) - 0.8) cos 30 deg - 16.25) mm
    with pytest.raises(ParameterError, match=r"^bracket_axle_fillet_radius_m=0\.005 is out of range: valid \[0, 0\.00397\]"):
        load_design("paper", overrides={"bracket_axle_flats_ratio": 0.65, "bracket_axle_fillet_radius_m": 0.005})


def test_wider_filleted_axle_keys_the_wheel_without_interference():
    from kneedesign.geometry.assembly import assemble, interferences

    asm = assemble(load_design("paper", overrides={"bracket_axle_flats_ratio": 0.62,
                                                   "bracket_axle_fillet_radius_m": 0.004}))
    assert interferences(asm) == []
    assert all(asm.parts[n].mesh.is_watertight for n in ("knee_bracket", "knee_wheel"))
    base = assemble(_hex()).parts
    # the hex takes from the wheel's hub about what it adds to the bracket (one material), less the axle's
    # rounded corners through the wheel's sharp bore (0.2 g)
    moved = [asm.parts[n].mass.mass_kg - base[n].mass.mass_kg for n in ("knee_bracket", "knee_wheel")]
    assert moved[0] > 0.01 and -3e-4 < sum(moved) < 0


@pytest.mark.parametrize("name", ["bracket_fillet_radius_m", "bracket_face_fillet_radius_m",
                                  "bracket_axle_fillet_radius_m"])
def test_a_fillet_is_none_or_at_least_the_printable_minimum(name):
    """A 0.01 mm axle fillet's facets (edges to 1e-7 m) left tetgen meshing without end in an optimiser trial:
    every fillet is 0 or at least MIN_FILLET_M."""
    from kneedesign.params import MIN_FILLET_M

    load_design("paper", overrides={name: 0.0})
    load_design("paper", overrides={name: MIN_FILLET_M})
    with pytest.raises(ParameterError, match=rf"{name}=0\.0003 is out of range: valid 0 \(none\) or at least 0\.0005 m"):
        load_design("paper", overrides={name: 0.0003})


# --- the drive-face fillet (`bracket_drive_fillet_radius_m`): where the arm, behind the flange beside the drive,
# meets the drive face at the drive's clearance cut
def _drive_corner_edges(mesh: trimesh.Trimesh, reach_m: float) -> np.ndarray:
    """Dihedral turns [deg] of the concave edges within `reach_m` of the drive cut's rim (r = 52 mm, y = 0)."""
    from kneedesign.params import DRIVE_GAP_M, KFE_DRIVE_RADIUS_M

    mid = mesh.vertices[mesh.face_adjacency_edges].mean(axis=1)
    r = np.hypot(mid[:, 0], mid[:, 2])
    near = np.hypot(r - (KFE_DRIVE_RADIUS_M + DRIVE_GAP_M), mid[:, 1]) < reach_m
    return np.degrees(mesh.face_adjacency_angles[near & ~mesh.face_adjacency_convex])


def test_the_drive_face_fillet_rounds_the_drive_cuts_rim():
    """The shipped arm reaches behind the flange (y < 0) beside the drive, and the drive's clearance cut leaves it a
    90 deg re-entrant edge on the drive face; a 2 mm fillet (the gap to the drive housing) turns it into kinks of one
    facet angle, its vertices on the true torus, the part watertight and 0.05 g heavier; it stays inside the gap."""
    from kneedesign.geometry.assembly import build_parts
    from kneedesign.geometry.bracket import drive_fillet_torus
    from kneedesign.loads.fea import SHARP_EDGE_DEG

    sharp, rounded = (build_parts(load_design("paper", overrides={"bracket_drive_fillet_radius_m": r}))["knee_bracket"]
                      for r in (0.0, 0.002))
    assert _drive_corner_edges(sharp.mesh, 0.001).max() == pytest.approx(90.0, abs=0.5)
    turns = _drive_corner_edges(rounded.mesh, 0.003)
    assert rounded.mesh.is_watertight and turns.max() < SHARP_EDGE_DEG
    assert 0 < rounded.mass_kg - sharp.mass_kg < 1e-4
    point, axis, major, rho, seg, arc = drive_fillet_torus(load_design("paper", overrides={
        "bracket_drive_fillet_radius_m": 0.002}))
    v = rounded.mesh.vertices
    on = (v[:, 1] < 1e-9) & (v[:, 1] > -rho - 1e-9) & (np.hypot(v[:, 0], v[:, 2]) < major + rho + 1e-9) \
        & (np.hypot(v[:, 0], v[:, 2]) > major - 1e-9)
    dist = np.hypot(np.hypot(v[on, 0], v[on, 2]) - major, v[on, 1] - point[1])
    # the revolved profile's vertices are on the torus (to manifold3d's 10 nm), where the arm's faces cut its facets
    # within their sagitta
    sagitta = (major + rho) * (1 - np.cos(np.pi / seg)) + rho * (1 - np.cos(np.pi / (4 * arc)))
    assert on.sum() > 20 and np.all((dist <= rho + 1e-8) & (dist >= rho - sagitta))
    assert np.mean(np.abs(dist - rho) < 1e-8) > 0.5
    assert np.all(np.hypot(v[:, 0], v[:, 2])[v[:, 1] < -1e-9] >= major - 1e-9)  # no material inside the drive's 50 mm
    assert major == pytest.approx(0.05)
    assert drive_fillet_torus(load_design("paper")) is None


def test_the_drive_face_fillet_is_validated():
    with pytest.raises(ParameterError, match=r"bracket_drive_fillet_radius_m=0\.0025 is out of range: valid \[0, 0\.002\]"):
        load_design("paper", overrides={"bracket_drive_fillet_radius_m": 0.0025})
    with pytest.raises(ParameterError, match=r"bracket_drive_fillet_radius_m=0\.0003 is out of range: valid 0 \(none\)"):
        load_design("paper", overrides={"bracket_drive_fillet_radius_m": 0.0003})

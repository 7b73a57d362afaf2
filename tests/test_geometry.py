"""Parametric parts: valid manifolds for any valid parameters, masses that match closed forms."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from kneedesign.errors import ParameterError
from kneedesign.geometry.assembly import build_parts, shank_mass
from kneedesign.geometry.layout import knee_layout
from kneedesign.geometry.mesh import MassProps, combine
from kneedesign.materials import load_materials
from kneedesign.params import PARAMS, Design, load_design

FLOAT_KEYS = ["shin_tilt_deg", "wheel_radius_m", "wheel_width_m", "wheel_tread_edge_radius_m",
              "wheel_rim_thickness_m", "wheel_hub_radius_m", "wheel_web_thickness_m", "wheel_spoke_width_m",
              "wheel_grouser_height_m", "wheel_lateral_offset_m", "wheel_radial_offset_m",
              "bracket_flange_radius_m", "bracket_flange_thickness_m", "bracket_bolt_circle_radius_m",
              "bracket_bolt_diameter_m", "bracket_wall_thickness_m", "bracket_clamp_offset_m",
              "bracket_clamp_length_m", "shin_length_m", "shin_outer_diameter_m", "shin_inner_diameter_m",
              "shin_lateral_offset_m"]
INT_KEYS = ["wheel_spoke_count", "wheel_hole_count", "wheel_grouser_count", "bracket_bolt_count"]


@st.composite
def designs(draw):
    vals = {}
    for k in FLOAT_KEYS:
        m = PARAMS[k].metadata
        lo = m["lo"] + (1e-4 if m["lo_open"] else 0.0)
        vals[k] = draw(st.floats(lo, m["hi"], allow_nan=False))
    for k in INT_KEYS:
        m = PARAMS[k].metadata
        vals[k] = draw(st.integers(m["lo"], min(m["hi"], 12)))
    vals["mesh_segments"] = draw(st.integers(16, 40))
    try:
        return Design(**vals)
    except ParameterError:
        assume(False)


@settings(max_examples=int(os.environ.get("KD_EXAMPLES", 25)), deadline=None, suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow])
@given(designs())
def test_every_part_is_a_watertight_manifold_with_positive_volume(d):
    parts = build_parts(d)
    assert set(parts) == {"knee_wheel", "knee_bracket", "shin", "foot"}
    for p in parts.values():
        assert p.mesh.is_watertight
        assert p.mesh.is_winding_consistent
        assert p.mesh.volume > 0
        assert p.mass_kg > 0
        assert np.all(np.linalg.eigvalsh(p.inertia_kgm2) > 0)


def test_shin_tube_mass_matches_the_closed_form():
    d = load_design("paper", overrides={"mesh_segments": 256})
    lay = knee_layout(d)
    p = build_parts(d)["shin"]
    rho = load_materials()[d.shin_material].density_kg_m3
    length = lay.shin_end_s_m - lay.clamp_top_s_m
    ro, ri = d.shin_outer_diameter_m / 2, d.shin_inner_diameter_m / 2
    # a polygon of n sides inscribed in the circle has area n/2 r^2 sin(2 pi/n)
    n = d.mesh_segments
    area = n / 2 * math.sin(2 * math.pi / n) * (ro ** 2 - ri ** 2)
    assert p.mass_kg == pytest.approx(rho * area * length, rel=1e-6)
    # the tube's CoM is its mid-point on the tilted axis
    np.testing.assert_allclose(p.com_m, lay.point_on_shin((lay.shin_end_s_m + lay.clamp_top_s_m) / 2), atol=1e-9)


def test_foot_is_a_solid_sphere_of_the_stock_foot_mass():
    d = load_design("paper", overrides={"mesh_segments": 128})
    foot = build_parts(d)["foot"]
    assert foot.mass_kg == pytest.approx(0.25)
    np.testing.assert_allclose(np.diag(foot.inertia_kgm2), 0.4 * 0.25 * 0.03 ** 2 * np.ones(3), rtol=0.02)


def test_combine_is_the_parallel_axis_theorem():
    a = MassProps(2.0, np.array([0.0, 0.0, 0.5]), np.zeros((3, 3)))
    b = MassProps(2.0, np.array([0.0, 0.0, -0.5]), np.zeros((3, 3)))
    c = combine([a, b])
    assert c.mass_kg == 4.0
    np.testing.assert_allclose(c.com_m, 0.0)
    np.testing.assert_allclose(np.diag(c.inertia_kgm2), [1.0, 1.0, 0.0])  # 4 kg at 0.5 m: 4*0.25


def test_shank_link_lumps_bracket_shin_and_foot():
    parts = build_parts(load_design("paper"))
    sm = shank_mass(parts)
    assert sm.mass_kg == pytest.approx(sum(parts[n].mass_kg for n in ("knee_bracket", "shin", "foot")))


def test_tilt_moves_the_shin_outwards_about_the_forward_axis():
    lay0 = knee_layout(load_design("paper", overrides={"shin_tilt_deg": 0}))
    lay7 = knee_layout(load_design("paper", overrides={"shin_tilt_deg": 7}))
    d = load_design("paper")
    assert lay7.foot_frame_m[1] - lay0.foot_frame_m[1] == pytest.approx(d.shin_length_m * math.sin(math.radians(7)))
    assert lay7.foot_frame_m[0] == pytest.approx(lay0.foot_frame_m[0])  # no fore-aft change


def test_a_hairline_shin_bore_is_rejected_not_meshed():
    # found by hypothesis: a 5e-324 m bore made manifold3d fail with InvalidConstruction
    with pytest.raises(ParameterError, match="shin_inner_diameter_m"):
        Design(shin_inner_diameter_m=5e-324)
    assert build_parts(Design(shin_inner_diameter_m=0.0, mesh_segments=16))["shin"].mesh.is_watertight


def test_rotation_onto_any_axis_is_orthonormal_even_next_to_minus_z():
    # found by hypothesis: a 1e-7 deg tilt put the shin axis next to -z and divided by 1 + cos = 0
    from kneedesign.geometry.mesh import rotation_z_to

    axes = list(np.random.default_rng(0).normal(size=(50, 3))) + [[1e-8, 0, -1], [0, 1e-7, -1], [0, 0, -1], [0, 0, 1]]
    for a in axes:
        R = rotation_z_to(a)
        np.testing.assert_allclose(R @ [0, 0, 1], np.asarray(a) / np.linalg.norm(a), atol=1e-12)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)

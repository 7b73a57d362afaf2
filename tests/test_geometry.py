"""Parametric parts: valid manifolds for any valid parameters, masses that match closed forms."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from kneedesign.errors import ParameterError
from kneedesign.geometry.assembly import build_parts, distal_mass, shank_mass
from kneedesign.geometry.layout import knee_layout, shin_pitch_rad, stock_from_shank
from kneedesign.geometry.mesh import MassProps, combine
from kneedesign.materials import load_materials
from kneedesign.params import PARAMS, Design, load_design

FLOAT_KEYS = ["shin_tilt_deg", "wheel_radius_m", "wheel_width_m", "wheel_tread_edge_radius_m",
              "wheel_rim_thickness_m", "wheel_hub_radius_m", "wheel_web_thickness_m", "wheel_spoke_width_m",
              "wheel_grouser_height_m", "wheel_lateral_offset_m", "wheel_radial_offset_m",
              "bracket_flange_radius_m", "bracket_flange_thickness_m", "bracket_bolt_circle_radius_m",
              "bracket_bolt_diameter_m", "bracket_wall_thickness_m", "bracket_clamp_offset_m",
              "bracket_clamp_length_m", "shin_length_m", "shin_outer_diameter_m", "shin_inner_diameter_m",
              "shin_lateral_offset_m", "shin_forward_offset_m"]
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


def test_shank_link_lumps_bracket_and_shin_and_the_foot_is_its_own_link():
    parts = build_parts(load_design("paper"))
    assert shank_mass(parts).mass_kg == pytest.approx(sum(parts[n].mass_kg for n in ("knee_bracket", "shin")))
    assert distal_mass(parts).mass_kg == pytest.approx(sum(p.mass_kg for p in parts.values()))


def test_default_shin_keeps_the_stock_kfe_to_foot_vector_at_tilt_0():
    # anymal_c_lumped.yaml joints.LF.FOOT.xyz_A: the foot 0.08795 m ahead of and 0.33797 m below the KFE axis
    d = load_design("paper", overrides={"shin_tilt_deg": 0})
    lay = knee_layout(d)
    for front, sx in ((True, 1.0), (False, -1.0)):
        foot = stock_from_shank(d, front) @ lay.foot_frame_m
        # the default length is the stock one rounded to 1 um: the drop comes out within 0.2 um
        np.testing.assert_allclose(foot[[0, 2]], [sx * 0.08795, -0.33797], atol=2e-7)
    assert np.linalg.norm(lay.foot_frame_m - lay.shin_pivot_m) == pytest.approx(d.shin_length_m, abs=1e-15)
    assert math.degrees(shin_pitch_rad(d)) == pytest.approx(14.587, abs=1e-3)  # atan(0.08795 / 0.33797)


@pytest.mark.parametrize("tilt_deg", [-10.0, 7.0, 20.0])
def test_tilted_foot_is_the_tilt0_foot_turned_about_the_axis_normal_to_the_shin(tilt_deg):
    d0 = load_design("paper", overrides={"shin_tilt_deg": 0})
    d = load_design("paper", overrides={"shin_tilt_deg": tilt_deg})
    lay0, lay = knee_layout(d0), knee_layout(d)
    th = math.radians(tilt_deg)
    # shank frame: a turn by the tilt about x through the pivot (x is normal to the shin in the sagittal plane)
    Rx = np.array([[1, 0, 0], [0, math.cos(th), -math.sin(th)], [0, math.sin(th), math.cos(th)]])
    for key in ("foot_frame_m", "foot_sphere_center_m", "clamp_center_m"):
        v0 = getattr(lay0, key) - lay0.shin_pivot_m
        np.testing.assert_allclose(getattr(lay, key) - lay.shin_pivot_m, Rx @ v0, atol=1e-15)
    # outwards by shin_length sin(tilt), and the stock frame's sagittal components shrink by cos(tilt)
    assert lay.foot_frame_m[1] - lay0.foot_frame_m[1] == pytest.approx(d.shin_length_m * math.sin(th), abs=1e-15)
    R = stock_from_shank(d)
    np.testing.assert_allclose((R @ lay.foot_frame_m)[[0, 2]], math.cos(th) * (R @ lay0.foot_frame_m)[[0, 2]],
                               atol=1e-15)
    # the shin leaves the sagittal plane by exactly the tilt
    assert math.asin(lay.shin_axis[1]) == pytest.approx(th, abs=1e-15)


def test_shin_forward_offset_is_validated_against_the_shin_length():
    with pytest.raises(ParameterError, match=r"shin_forward_offset_m=0\.15 is out of range: valid \[-0\.1, 0\.1\] m"):
        Design(shin_length_m=0.2, shin_forward_offset_m=0.15)
    with pytest.raises(ParameterError, match=r"shin_forward_offset_m=0\.2 is out of range: valid \[-0\.15, 0\.15\] m"):
        Design(shin_forward_offset_m=0.2)
    assert Design(shin_forward_offset_m=0.0).shin_forward_offset_m == 0.0  # the shin straight below the KFE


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

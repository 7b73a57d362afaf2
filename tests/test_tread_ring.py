"""The bolt-on tread ring: a part added through the registry alone (params, one geometry module, one PARTS row)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kneedesign.errors import ParameterError
from kneedesign.geometry.assembly import build_parts, interferences, wheel_mass, wheel_outer_radius_m
from kneedesign.geometry.layout import knee_layout
from kneedesign.geometry.mesh import combine
from kneedesign.geometry.tread_ring import ring_profile
from kneedesign.geometry.wheel import STATIONS_PER_RIM_SEGMENT, rim_segment_count
from kneedesign.materials import load_materials
from kneedesign.params import load_design

RING = {"tread_ring": True, "mesh_segments": 32}


@pytest.fixture(scope="module")
def ring_design():
    return load_design("paper", overrides=RING)


@pytest.fixture(scope="module")
def ring_parts(ring_design):
    return build_parts(ring_design)


def _faceting(d) -> float:
    """Volume factor of a profile revolved in N straight segments: sin(2 pi / N) / (2 pi / N)."""
    a = 2 * math.pi / (STATIONS_PER_RIM_SEGMENT * rim_segment_count(d))
    return math.sin(a) / a


def test_ring_off_leaves_every_design_unchanged():
    """A design without the ring has the same hash and parameters as before the ring existed."""
    d = load_design("paper")
    on = load_design("paper", overrides={"tread_ring": True})
    assert "tread_ring" not in d.as_dict() and "tread_ring_width_m" not in d.hashed_dict()
    assert on.as_dict()["tread_ring"] is True and on.hash != d.hash
    assert "tread_ring" not in build_parts(load_design("paper", overrides={"mesh_segments": 24}))


def test_ring_volume_and_mass_follow_pappus(ring_design, ring_parts):
    """V = 2 pi x_c A of the profile (times the faceting factor of the revolve); m = rho V (PU 90A)."""
    d = ring_design
    polys = ring_profile(d).to_polygons()
    area = moment = 0.0
    for poly in polys:  # shoelace: area and first moment about the axle (x = radius)
        p = np.asarray(poly, float)
        q = np.roll(p, -1, axis=0)
        cross = p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]
        area += cross.sum() / 2
        moment += ((p[:, 0] + q[:, 0]) * cross).sum() / 6
    expected = 2 * math.pi * moment * _faceting(d)
    ring = ring_parts["tread_ring"]
    assert ring.mesh.is_watertight and ring.material == "polyurethane_90a"
    assert ring.mesh.volume == pytest.approx(expected, rel=2e-3)  # the profile's own arc faceting
    rho = load_materials()["polyurethane_90a"].density_kg_m3
    assert ring.mass.mass_kg == pytest.approx(rho * ring.mesh.volume, rel=1e-9)


def test_ring_is_the_contact_surface_and_joins_the_wheel_link(ring_design, ring_parts):
    d = ring_design
    lay = knee_layout(d)
    n = STATIONS_PER_RIM_SEGMENT * rim_segment_count(d)
    r = wheel_outer_radius_m(ring_parts, lay)
    crown = d.wheel_radius_m + d.tread_ring_thickness_m
    assert crown * math.cos(math.pi / n) - 1e-9 <= r <= crown + 1e-9  # inscribed polygon of the crown
    assert r > d.wheel_radius_m + 0.5 * d.tread_ring_thickness_m  # the wheel's own tread is inside
    lumped = wheel_mass(ring_parts)
    both = combine([ring_parts["knee_wheel"].mass, ring_parts["tread_ring"].mass])
    assert lumped.mass_kg == pytest.approx(both.mass_kg, rel=1e-12)
    v = ring_parts["tread_ring"].mesh.vertices
    assert np.ptp(v[:, 1]) == pytest.approx(d.tread_ring_width_m, rel=1e-6)


def test_ring_fits_over_the_wheel_without_interference(ring_design):
    assert interferences(ring_design) == []


def test_bad_ring_parameters_name_the_parameter():
    with pytest.raises(ParameterError, match=r"^tread_ring_width_m=0.05 .*at most the wheel width"):
        load_design("paper", overrides={"tread_ring": True, "tread_ring_width_m": 0.05})
    with pytest.raises(ParameterError, match=r"^wheel_grouser_count=.*tread_ring"):
        load_design("paper", overrides={"tread_ring": True, "wheel_grouser_count": 12})
    with pytest.raises(ParameterError, match=r"^tread_ring_thickness_m=0.03 is out of range"):
        load_design("paper", overrides={"tread_ring": True, "tread_ring_thickness_m": 0.03})


def test_ring_build_has_mesh_collision_and_bom_row(tmp_path):
    """End to end: STL, hulls and spheres on the wheel link, mass in the URDF, a bom.md row, and clearance."""
    from kneedesign.build import build_design
    from kneedesign.export.common import export_design

    d = load_design("paper", overrides={**RING, "mesh_segments": 48})
    b = build_design(d, tmp_path / "b", progress=False, render=False)
    j = b.design_json
    assert j["files"]["meshes"]["tread_ring"] == "meshes/tread_ring.stl"
    assert (tmp_path / "b" / "meshes" / "tread_ring.stl").is_file()
    dec = j["decomposition"]["tread_ring"]
    assert dec["spheres"]["count"] > 0 and dec["hulls"]["count"] > 0
    urdf = (tmp_path / "b" / j["files"]["urdf"]).read_text()
    assert '<visual name="LF_tread_ring_visual">' in urdf and 'collision name="LF_tread_ring_sphere_0"' in urdf
    parts = j["mass"]["parts"]
    assert j["mass"]["total_kg"] == pytest.approx(
        j["mass"]["stock_total_kg"] + j["mass"]["added_kg"], rel=1e-12)
    assert parts["tread_ring"]["material"] == "polyurethane_90a" and parts["tread_ring"]["mass_kg"] > 0.05
    checks = {c["name"]: c["pass"] for c in j["checks"]}
    assert checks["parts_do_not_interfere"] and checks["mjcf_mass_equals_urdf"]
    assert "stand" in j["clearance"]["poses"]
    export_design(d, "stl", tmp_path / "stl")
    bom = (tmp_path / "stl" / "bom.md").read_text()
    assert f"| tread_ring | `tread_ring_{d.hash[:8]}.stl` | 4 | polyurethane_90a |" in bom
    assert (tmp_path / "stl" / f"tread_ring_{d.hash[:8]}.stl").is_file()

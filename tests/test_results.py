"""Typed build results: design.json is written from them and read back into them, byte for byte."""

from __future__ import annotations

import json
from dataclasses import FrozenInstanceError

import pytest

from kneedesign.build import build_design
from kneedesign.geometry.parts import FOOT_PART, SHIN_PART, WHEEL_PART
from kneedesign.params import load_design
from kneedesign.results import BuildResult, Layout


@pytest.mark.parametrize("fixture", ["paper_build", "stock_build", "tilt0_build"])
def test_design_json_round_trips_through_the_typed_result(fixture, request):
    res = request.getfixturevalue(fixture)
    text = (res.out_dir / "design.json").read_text()
    assert res.to_text() == text
    again = BuildResult.from_json(json.loads(text), res.out_dir)
    assert again.to_text() == text
    assert again == res.at(res.out_dir)  # every typed field equal


def test_typed_fields_are_the_design_json_values(paper_build):
    res, j = paper_build, json.loads((paper_build.out_dir / "design.json").read_text())
    assert res.files.urdf == j["files"]["urdf"] and res.files.meshes[WHEEL_PART] == j["files"]["meshes"][WHEEL_PART]
    assert res.mass.total_kg == j["mass"]["total_kg"]
    assert res.mass.parts[SHIN_PART].mass_kg == j["mass"]["parts"][SHIN_PART]["mass_kg"]
    foot = res.mass.parts[FOOT_PART].mass_props
    assert foot.mass_kg == pytest.approx(load_design("paper").foot_mass_kg)
    assert res.poses.crawl.q_rad == j["poses"]["crawl"]["q_rad"]
    assert res.poses.training()[0] == "crawl"
    assert res.layout == Layout.from_json(j["layout_m"])
    assert res.layout.wheel_center_m[1] == pytest.approx(load_design("paper").wheel_lateral_offset_m)
    assert res.clearance.full_rom is j["clearance"]["full_rom"]
    assert res.decomposition.parts[WHEEL_PART].sphere_count == j["decomposition"][WHEEL_PART]["spheres"]["count"]
    assert [c.name for c in res.checks] == [c["name"] for c in j["checks"]]


def test_results_are_read_only(paper_build):
    with pytest.raises(TypeError):
        paper_build.mass.parts[SHIN_PART] = None
    with pytest.raises(TypeError):
        paper_build.clearance.legs["LF"] = None
    with pytest.raises(FrozenInstanceError):
        paper_build.clearance.full_rom = False
    j = paper_build.design_json
    j["mass"]["total_kg"] = 0.0  # a fresh dict: the result is unchanged
    assert paper_build.mass.total_kg > 50


def test_a_cached_build_gives_the_same_typed_result(paper_build, tmp_path):
    again = build_design(load_design("paper"), tmp_path / "again", progress=False, render=False)
    assert again.from_cache
    assert again.to_text() == paper_build.to_text()
    assert again.at(paper_build.out_dir, paper_build.from_cache) == paper_build


def test_the_clearance_and_decomposition_blocks_are_typed_all_the_way_down(paper_build, tilt0_build):
    """Every leaf of the two deep sections is a field (no dict read by key path): a leg's free range, a pose's
    collisions, a ring of the wheel's sphere layout, a part's hull files."""
    from kneedesign.results import HullFigures, JointClearance, PoseClearance, SphereFigures, SphereRing

    for res in (paper_build, tilt0_build):
        j = json.loads((res.out_dir / "design.json").read_text())
        c, jc = res.clearance, j["clearance"]
        lf = c.legs["LF"]
        assert isinstance(lf, JointClearance) and lf.free_range_rad == tuple(jc["legs"]["LF"]["free_range_rad"])
        assert lf.mounting_pairs == tuple(tuple(p) for p in jc["legs"]["LF"]["mounting_pairs"])
        crawl = c.pose("crawl")
        assert isinstance(crawl, PoseClearance)
        assert list(map(list, crawl.collisions)) == jc["poses"]["crawl"]["collisions"]
        assert c.hfe.available and c.hfe.legs["RH"].nominal_rad == jc["hfe"]["legs"]["RH"]["nominal_rad"]
        assert c.tolerances["angle_tol_rad"] == jc["tolerances"]["angle_tol_rad"]
        wheel = res.decomposition.parts[WHEEL_PART]
        assert isinstance(wheel.spheres, SphereFigures) and isinstance(wheel.hulls, HullFigures)
        jw = j["decomposition"][WHEEL_PART]
        assert wheel.spheres.rings and all(isinstance(r, SphereRing) for r in wheel.spheres.rings)
        assert sum(r.count for r in wheel.spheres.rings) == wheel.spheres.count == jw["spheres"]["count"]
        assert wheel.hull_files == tuple(jw["hulls"]["files"]) and len(wheel.hull_files) == wheel.hulls.count
        assert res.decomposition.parts["knee_bracket"].spheres.rings is None  # greedy cover: no layout
    assert tilt0_build.clearance.pose("crawl").collisions and not paper_build.clearance.pose("crawl").collisions


def test_a_block_without_a_crawl_pose_and_a_block_with_an_unknown_key():
    from kneedesign.results import Clearance, HfeClearance, HullFigures

    hfe = {"pose": "crawl", "available": False, "reason": "no crawl pose given"}
    assert HfeClearance.from_json(hfe).to_json() == hfe
    hulls = {"count": 1, "max_vertices": 8, "excess_volume_ratio": 0.0, "excess_target": 0.05,
             "meets_excess_target": True, "method": "exact", "warnings": []}
    assert HullFigures.from_json(hulls).to_json() == hulls  # no files before the build writes them
    with pytest.raises(ValueError, match="unknown keys new_figure"):
        HullFigures.from_json(hulls | {"new_figure": 1.0})  # read whole: nothing is dropped on the way out
    with pytest.raises(ValueError, match="clearance: unknown keys"):
        Clearance.from_json({"extra": 1})

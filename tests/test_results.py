"""Typed build results: design.json is written from them and read back into them, byte for byte."""

from __future__ import annotations

import json

import pytest

from kneedesign.build import build_design
from kneedesign.geometry.parts import FOOT_PART, SHIN_PART, WHEEL_PART
from kneedesign.params import load_design
from kneedesign.results import BuildResult, Layout


@pytest.mark.parametrize("fixture", ["paper_build", "stock_build"])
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
        paper_build.clearance.section["full_rom"] = False
    j = paper_build.design_json
    j["mass"]["total_kg"] = 0.0  # a fresh dict: the result is unchanged
    assert paper_build.mass.total_kg > 50


def test_a_cached_build_gives_the_same_typed_result(paper_build, tmp_path):
    again = build_design(load_design("paper"), tmp_path / "again", progress=False, render=False)
    assert again.from_cache
    assert again.to_text() == paper_build.to_text()
    assert again.at(paper_build.out_dir, paper_build.from_cache) == paper_build

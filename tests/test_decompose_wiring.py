"""Collision geometry in a build: URDF spheres, MJCF hulls or spheres, and the robot settling on them."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest

from kneedesign import build as build_module
from kneedesign.params import load_design

LEGS = ("LF", "RF", "LH", "RH")


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("kd_cache")


def _build(out, cache_dir, monkeypatch, mjcf_kind: str):
    monkeypatch.setenv("KNEEDESIGN_CACHE", str(cache_dir))
    d = load_design("paper", None, {"shin_tilt_deg": 7.0, "mjcf_collision": mjcf_kind})
    return build_module.build_design(d, out, progress=False, render=False, use_cache=False)


def _module_build(tmp_path_factory, cache_dir, mjcf_kind: str):
    mp = pytest.MonkeyPatch()
    try:
        yield _build(tmp_path_factory.mktemp(mjcf_kind), cache_dir, mp, mjcf_kind)
    finally:
        mp.undo()


@pytest.fixture(scope="module")
def hull_build(tmp_path_factory, cache_dir):
    yield from _module_build(tmp_path_factory, cache_dir, "hulls")


@pytest.fixture(scope="module")
def sphere_build(tmp_path_factory, cache_dir):
    yield from _module_build(tmp_path_factory, cache_dir, "spheres")


def test_design_json_has_the_decomposition_block(hull_build):
    block = hull_build.design_json["decomposition"]
    assert block["urdf_collision"] == "spheres" and block["mjcf_collision"] == "hulls"
    for part in ("knee_wheel", "knee_bracket", "shin"):
        entry = block[part]
        assert {"target", "spheres", "hulls"} <= set(entry)
        for key in ("count", "coverage_1mm", "max_protrusion_m", "excess_volume_ratio"):
            assert key in entry["spheres"]
        for key in ("count", "max_vertices", "excess_volume_ratio"):
            assert key in entry["hulls"]
        assert entry["hulls"]["count"] <= 32 and entry["hulls"]["max_vertices"] <= 64
    assert block["knee_wheel"]["target"] == "convex_hull" and block["knee_bracket"]["target"] == "mesh"
    wheel = block["knee_wheel"]["spheres"]
    assert wheel["count"] <= 64 and wheel["tread_coverage_1mm"] >= 0.99 and wheel["max_protrusion_m"] <= 0.004
    on_disk = json.loads((hull_build.out_dir / "design.json").read_text())
    assert on_disk["decomposition"] == json.loads(json.dumps(block))


def test_hull_files_have_unique_basenames(hull_build):
    block = hull_build.design_json["decomposition"]
    files = [f for part in ("knee_wheel", "knee_bracket", "shin") for f in block[part]["hulls"]["files"]]
    names = [f.rsplit("/", 1)[-1] for f in files]
    assert len(set(names)) == len(names)
    assert all(f.startswith("collision/") and (hull_build.out_dir / f).is_file() for f in files)
    meshes = {p.name for p in (hull_build.out_dir / "meshes").iterdir()}
    assert not meshes & set(names)


def test_urdf_wheel_link_collides_as_spheres(hull_build):
    urdf = ET.parse(hull_build.out_dir / hull_build.design_json["files"]["urdf"]).getroot()
    count = hull_build.design_json["decomposition"]["knee_wheel"]["spheres"]["count"]
    for leg in LEGS:
        link = urdf.find(f"link[@name='{leg}_KNEE_WHEEL']")
        geoms = [c.find("geometry")[0].tag for c in link.findall("collision")]
        assert geoms == ["sphere"] * count
        shank = urdf.find(f"link[@name='{leg}_SHANK']")
        assert {c.find("geometry")[0].tag for c in shank.findall("collision")} == {"sphere"}
    # right legs mirror x and y of the left leg's spheres (the meshes turn 180 deg about z)
    lf = [c.find("origin").get("xyz") for c in urdf.find("link[@name='LF_KNEE_WHEEL']").findall("collision")]
    rf = [c.find("origin").get("xyz") for c in urdf.find("link[@name='RF_KNEE_WHEEL']").findall("collision")]
    a, b = np.array([list(map(float, s.split())) for s in lf]), np.array([list(map(float, s.split())) for s in rf])
    assert np.allclose(b, a * [-1.0, -1.0, 1.0])


def _settle(build, kind: str) -> dict:
    """Drop the robot into its crawl keyframe and step 1.5 s; worst floor penetration per body [m]."""
    model = mujoco.MjModel.from_xml_path(str(build.out_dir / build.design_json["files"]["scene"]))
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("crawl").id)
    wheel_geom = mujoco.mjtGeom.mjGEOM_MESH if kind == "hulls" else mujoco.mjtGeom.mjGEOM_SPHERE
    for leg in LEGS:
        body = model.body(f"{leg}_KNEE_WHEEL").id
        types = {int(model.geom_type[g]) for g in range(model.ngeom)
                 if model.geom_bodyid[g] == body and model.geom_group[g] == 3}
        assert types == {int(wheel_geom)}
    for _ in range(750):
        mujoco.mj_step(model, data)
    assert np.linalg.norm(data.qvel[:6]) < 0.05  # at rest
    depth = {}
    floor = model.geom("floor").id
    for c in data.contact[: data.ncon]:
        if floor not in (c.geom1, c.geom2):
            continue
        other = c.geom2 if c.geom1 == floor else c.geom1
        name = model.body(model.geom_bodyid[other]).name
        depth[name] = min(depth.get(name, 0.0), float(c.dist))
    return depth


@pytest.mark.parametrize("kind", ["hulls", "spheres"])
def test_robot_settles_on_its_knees_without_sinking(kind, hull_build, sphere_build):
    build = hull_build if kind == "hulls" else sphere_build
    assert build.design_json["decomposition"]["mjcf_collision"] == kind
    depth = _settle(build, kind)
    for leg in LEGS:
        assert f"{leg}_KNEE_WHEEL" in depth  # the knee wheel carries load in the crawl pose
        assert depth[f"{leg}_KNEE_WHEEL"] > -0.005

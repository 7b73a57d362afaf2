"""Robot description: the stock model reproduces ANYmal C; the knee model loads in yourdfpy and MuJoCo."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from kneedesign.describe.model import LEGS, RobotModel
from kneedesign.describe.poses import stand_q

# ANYmal C reference numbers (anymal_c_lumped.yaml, sanity section)
TOTAL_MASS_KG = 52.13485
FOOT_ZERO = {"LF": (0.44775, 0.30116, -0.62297), "RF": (0.44775, -0.30116, -0.62297),
             "LH": (-0.44775, 0.30116, -0.62297), "RH": (-0.44775, -0.30116, -0.62297)}
FOOT_STAND = {"LF": (0.461434804, 0.30116, -0.539544024), "RF": (0.461434804, -0.30116, -0.539544024),
              "LH": (-0.461434804, 0.30116, -0.539544024), "RH": (-0.461434804, -0.30116, -0.539544024)}


def _urdf(build):
    return (build.out_dir / build.design_json["files"]["urdf"]).read_text()


def _yourdfpy(build):
    import yourdfpy

    return yourdfpy.URDF.load(str(build.out_dir / build.design_json["files"]["urdf"]), load_meshes=True)


@pytest.mark.parametrize("q, ref", [({}, FOOT_ZERO), (stand_q(), FOOT_STAND)], ids=["zero", "stance"])
def test_stock_feet_and_mass_match_anymal_c(stock_build, q, ref):
    robot = _yourdfpy(stock_build)
    robot.update_cfg(np.array([q.get(j, 0.0) for j in robot.actuated_joint_names]))
    for leg, p in ref.items():
        np.testing.assert_allclose(robot.get_transform(f"{leg}_FOOT", "base")[:3, 3], p, atol=1e-3)
    model = RobotModel(_urdf(stock_build))
    assert model.total_mass_kg == pytest.approx(TOTAL_MASS_KG, rel=1e-3)
    assert stock_build.design_json["mass"]["total_kg"] == pytest.approx(TOTAL_MASS_KG, rel=1e-3)


def test_stock_whole_body_com_matches_reference(stock_build):
    model = RobotModel(_urdf(stock_build))
    np.testing.assert_allclose(model.com(model.fk(stand_q())), (-0.00900132421, -9.01296829e-05, -0.0632452932),
                               atol=1e-6)


def test_tilt_moves_every_foot_outwards_by_shin_length_sin_tilt(paper_build, tilt0_build):
    m7, m0 = RobotModel(_urdf(paper_build)), RobotModel(_urdf(tilt0_build))
    L = paper_build.design_json["params"]["shin_length_m"]
    expected = L * math.sin(math.radians(7.0))
    for q in ({}, stand_q()):
        f7, f0 = m7.fk(q), m0.fk(q)
        for leg in LEGS:
            side = 1.0 if leg[0] == "L" else -1.0  # outwards is +y on the left, -y on the right
            dy = side * (f7[f"{leg}_FOOT"][1, 3] - f0[f"{leg}_FOOT"][1, 3])
            assert dy > 0
            assert dy == pytest.approx(expected, abs=2e-3)


def test_knee_urdf_loads_in_yourdfpy_with_12_actuated_joints_and_wheel_links(paper_build):
    robot = _yourdfpy(paper_build)
    assert len(robot.actuated_joint_names) == 12
    for leg in LEGS:
        for link in ("HIP", "THIGH", "SHANK", "FOOT", "KNEE_WHEEL"):
            assert f"{leg}_{link}" in robot.link_map
        assert robot.joint_map[f"{leg}_KNEE_WHEEL_FIXED"].type == "fixed"
    text = _urdf(paper_build)
    assert "package://" not in text and "file://" not in text
    assert 'filename="../meshes/knee_wheel.stl"' in text


def test_right_legs_mirror_left_legs(paper_build):
    model = RobotModel(_urdf(paper_build))
    f = model.fk(stand_q())
    for a, b in (("LF", "RF"), ("LH", "RH")):
        for link in ("FOOT", "KNEE_WHEEL"):
            pa, pb = f[f"{a}_{link}"][:3, 3], f[f"{b}_{link}"][:3, 3]
            np.testing.assert_allclose(pb, pa * np.array([1, -1, 1]), atol=1e-9)
        ca = model.links[f"{a}_SHANK"].com_m
        cb = model.links[f"{b}_SHANK"].com_m
        np.testing.assert_allclose(cb, ca * np.array([-1, -1, 1]), atol=1e-12)  # 180 deg about z


def test_mjcf_mass_equals_urdf_mass_and_compiles_from_any_cwd(paper_build, tmp_path):
    import mujoco

    out = paper_build.out_dir
    urdf_mass = RobotModel(_urdf(paper_build)).total_mass_kg
    code = ("import mujoco, sys, numpy as np; m = mujoco.MjModel.from_xml_path(sys.argv[1]); "
            "print(float(np.sum(m.body_mass)), m.nu, m.nsensor)")
    for f in ("mjcf/anymal_c_knee.xml", "mjcf/scene.xml"):
        r = subprocess.run([sys.executable, "-c", code, str(out / f)], cwd=tmp_path, capture_output=True,
                           text=True, check=True)
        mass, nu, nsensor = r.stdout.split()
        assert float(mass) == pytest.approx(urdf_mass, abs=1e-6)
        assert int(nu) == 12
        assert int(nsensor) >= 7
    m = mujoco.MjModel.from_xml_path(str(out / "mjcf/anymal_c_knee.xml"))
    # visual geoms carry no mass and never collide
    vis = m.geom_group == 2
    assert vis.any() and np.all(m.geom_contype[vis] == 0) and np.all(m.geom_conaffinity[vis] == 0)
    for leg in LEGS:
        assert m.site(f"{leg}_foot").id >= 0 and m.site(f"{leg}_knee").id >= 0


def test_crawl_pose_has_every_wheel_and_foot_on_the_ground_and_a_lower_cog(paper_build):
    import mujoco

    j = paper_build.design_json
    assert j["cog_height_m"]["crawl"] < j["cog_height_m"]["stand"]
    m = mujoco.MjModel.from_xml_path(str(paper_build.out_dir / "mjcf/scene.xml"))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("crawl").id)
    mujoco.mj_forward(m, d)
    lowest = {}  # lowest world z of each body's collision geometry (mesh vertices, sphere bottoms)
    for g in range(m.ngeom):
        if m.geom_contype[g] == 0 or m.geom_bodyid[g] == 0:
            continue
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH:
            mid = m.geom_dataid[g]
            v = m.mesh_vert[m.mesh_vertadr[mid]: m.mesh_vertadr[mid] + m.mesh_vertnum[mid]]
            z = float(np.min(v @ d.geom_xmat[g].reshape(3, 3)[2] + d.geom_xpos[g][2]))
        elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
            z = float(d.geom_xpos[g][2] - m.geom_size[g][0])
        else:
            continue
        name = m.body(m.geom_bodyid[g]).name
        lowest[name] = min(z, lowest.get(name, np.inf))
    for leg in LEGS:
        assert lowest[f"{leg}_KNEE_WHEEL"] == pytest.approx(0.0, abs=1e-6)
        assert lowest[f"{leg}_FOOT"] == pytest.approx(0.0, abs=1e-6)
    assert min(lowest.values()) > -1e-6  # nothing below the ground
    # base and drives at least the clearance parameter above the ground
    assert j["poses"]["crawl"]["base_drive_clearance_m"] >= j["params"]["crawl_clearance_m"] - 1e-6
    # CoG height is the whole-body CoM above the ground
    mujoco.mj_resetDataKeyframe(m, d, m.key("crawl").id)
    mujoco.mj_forward(m, d)
    assert d.subtree_com[0][2] == pytest.approx(j["cog_height_m"]["crawl"], abs=1e-6)


def test_same_design_twice_gives_byte_identical_urdf_and_mjcf(paper_build, tmp_path):
    from kneedesign.build import build_design
    from kneedesign.params import load_design

    again = build_design(load_design("paper"), tmp_path / "again", progress=False, render=False, use_cache=False)
    for key in ("urdf", "mjcf", "scene"):
        f = paper_build.design_json["files"][key]
        assert (again.out_dir / f).read_bytes() == (paper_build.out_dir / f).read_bytes()

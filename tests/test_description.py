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
            assert dy == pytest.approx(expected, abs=1e-9)  # HFE and KFE turn about y: dy is exact


@pytest.mark.parametrize("q, ref", [({}, FOOT_ZERO), (stand_q(), FOOT_STAND)], ids=["zero", "stance"])
def test_untilted_knee_feet_land_on_the_stock_feet(tilt0_build, q, ref):
    """The knee shin keeps the stock KFE-to-foot vector: at tilt 0 every foot frame has the stock x and z."""
    frames = RobotModel(_urdf(tilt0_build)).fk(q)
    for leg, p in ref.items():
        # shin_length_m is the stock length rounded to 1 um: the foot comes out within 0.2 um
        np.testing.assert_allclose(frames[f"{leg}_FOOT"][[0, 2], 3], np.asarray(p)[[0, 2]], atol=2e-7)
        # laterally it sits shin_lateral_offset_m (0) outboard of the KFE drive face, the stock foot 13.05 mm
        side = 1.0 if leg[0] == "L" else -1.0
        assert side * frames[f"{leg}_FOOT"][1, 3] == pytest.approx(0.28811, abs=1e-9)


def test_paper_feet_are_the_untilted_feet_turned_outwards_about_the_axis_normal_to_the_shin(paper_build, tilt0_build):
    m7, m0 = RobotModel(_urdf(paper_build)), RobotModel(_urdf(tilt0_build))
    th = math.radians(paper_build.design_json["params"]["shin_tilt_deg"])
    for q in ({}, stand_q()):
        f7, f0 = m7.fk(q), m0.fk(q)
        for leg in LEGS:
            side = 1.0 if leg[0] == "L" else -1.0
            shank = f0[f"{leg}_SHANK"]  # pivot on the KFE axis (shin_lateral_offset_m = 0)
            u = shank[:3, 0]  # the shank frame's x axis: normal to the shin in the sagittal plane
            K = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
            R = np.eye(3) + math.sin(side * th) * K + (1 - math.cos(side * th)) * K @ K
            v0 = f0[f"{leg}_FOOT"][:3, 3] - shank[:3, 3]
            np.testing.assert_allclose(f7[f"{leg}_FOOT"][:3, 3] - shank[:3, 3], R @ v0, atol=1e-9)


def test_every_foot_link_carries_the_foot_and_the_stock_shank_plus_foot_is_the_reference_lump(
        paper_build, stock_build):
    from kneedesign.geometry.mesh import MassProps, combine, transformed

    paper = RobotModel(_urdf(paper_build))
    parts = paper_build.design_json["mass"]["parts"]
    for leg in LEGS:
        assert paper.links[f"{leg}_FOOT"].mass_kg == pytest.approx(parts["foot"]["mass_kg"], abs=1e-12)
        assert paper.links[f"{leg}_SHANK"].mass_kg == pytest.approx(
            parts["knee_bracket"]["mass_kg"] + parts["shin"]["mass_kg"], abs=1e-12)
    stock = RobotModel(_urdf(stock_build))
    # anymal_c_lumped.yaml bodies.LF.shank (SHANK + shank_fixed + FOOT, aligned frame)
    ref_com = [0.0612527695, 0.00546199925, -0.0806597811]
    ref_I = [[0.00881037982, 5.35713292e-05, 0.00181935369], [5.35713292e-05, 0.0101611414, -2.26604268e-05],
             [0.00181935369, -2.26604268e-05, 0.00154978408]]
    M = np.diag([1.0, -1.0, 1.0])  # RF mirrors LF in y
    for leg, R in (("LF", np.eye(3)), ("RF", M)):
        sh, ft = stock.links[f"{leg}_SHANK"], stock.links[f"{leg}_FOOT"]
        assert ft.mass_kg == pytest.approx(0.25, abs=1e-12)  # anymal.urdf LF_FOOT
        foot_xyz = stock.joints[f"{leg}_FOOT_FIXED"].T_parent[:3, 3]
        lump = combine([MassProps(sh.mass_kg, sh.com_m, sh.inertia_kgm2),
                        transformed(MassProps(ft.mass_kg, ft.com_m, ft.inertia_kgm2), np.eye(3), foot_xyz)])
        assert lump.mass_kg == pytest.approx(0.58842, abs=1e-12)
        np.testing.assert_allclose(lump.com_m, R @ ref_com, atol=1e-9)
        np.testing.assert_allclose(lump.inertia_kgm2, R @ np.array(ref_I) @ R, atol=1e-9)


@pytest.mark.parametrize("which", ["paper", "stock"])
def test_mujoco_urdf_import_keeps_the_urdf_mass_and_the_feet(which, paper_build, stock_build, tmp_path):
    """`MjModel.from_xml_path` on the URDF itself (its <mujoco> block): meshes resolve from any cwd,
    visuals and FOOT bodies survive, the total is the URDF's. MuJoCo fixes the base of a URDF: no free joint."""
    build = paper_build if which == "paper" else stock_build
    path = build.out_dir / build.design_json["files"]["urdf"]
    code = ("import mujoco, sys, numpy as np; m = mujoco.MjModel.from_xml_path(sys.argv[1]); "
            "print(float(np.sum(m.body_mass)), m.njnt, int((m.jnt_type == 0).sum()), m.nmesh, "
            "int((m.geom_contype == 0).sum()), ' '.join(f'{m.body(f\"{l}_FOOT\").mass[0]:.12g}' "
            "for l in ('LF', 'RF', 'LH', 'RH')))")
    r = subprocess.run([sys.executable, "-c", code, str(path)], cwd=tmp_path, capture_output=True, text=True,
                       check=True)
    mass, njnt, nfree, nmesh, nvisual, *feet = r.stdout.split()
    model = RobotModel(path.read_text())
    assert float(mass) == pytest.approx(model.total_mass_kg, abs=1e-6)
    assert (int(njnt), int(nfree)) == (12, 0)
    assert int(nvisual) > 0 and int(nmesh) == (3 if which == "paper" else 0)
    for leg, m_kg in zip(LEGS, feet):
        assert float(m_kg) == pytest.approx(model.links[f"{leg}_FOOT"].mass_kg, abs=1e-12)


@pytest.mark.parametrize("which", ["paper", "stock"])
def test_mjcf_default_pose_is_above_the_floor_with_every_joint_at_zero(which, paper_build, stock_build):
    import mujoco

    build = paper_build if which == "paper" else stock_build
    m = mujoco.MjModel.from_xml_path(str(build.out_dir / build.design_json["files"]["scene"]))
    d = mujoco.MjData(m)
    mujoco.mj_resetData(m, d)
    mujoco.mj_forward(m, d)
    assert np.all(d.qpos[7:] == 0.0)  # joint angles keep their meaning: qpos0 is the zero configuration
    floor = m.geom("floor").id
    robot = [g for g in range(m.ngeom) if m.geom_bodyid[g] != 0 and (m.geom_contype[g] or m.geom_conaffinity[g])]
    dist = [mujoco.mj_geomDistance(m, d, floor, g, 1.0, None) for g in robot]
    assert min(dist) >= -1e-3  # no floor penetration beyond 1 mm
    assert min(dist) <= 1e-3   # and the straight legs start on the floor, not dropped from a height
    assert d.ncon == 0 or d.contact.dist[: d.ncon].min() >= -1e-3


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

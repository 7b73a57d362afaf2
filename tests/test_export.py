"""Exports for training repos and printing: each one read back by more than one consumer.

One build of the paper design per session (private cache, tests/conftest.py); each target is exported
once per module and the tests read the files.
"""

from __future__ import annotations

import json
import math
import re
import sys
import types
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from kneedesign.describe.model import LEGS, JOINT_NAMES, RobotModel
from kneedesign.params import load_design

NAME = "anymal_c_knee"


@pytest.fixture(scope="module")
def design():
    return load_design("paper")


@pytest.fixture(scope="module")
def exports(paper_exports):
    return paper_exports


@pytest.fixture(scope="module")
def build(exports, tmp_path_factory, design):
    from kneedesign.build import build_design

    return build_design(design, tmp_path_factory.mktemp("b") / "out", progress=False, render=False)


def lg_urdf(exports) -> Path:
    return exports["legged_gym"].out_dir / f"resources/robots/{NAME}/urdf/{NAME}.urdf"


def urdf_root(path: Path) -> ET.Element:
    return ET.parse(path).getroot()


# ---------------------------------------------------------------------------------------------- URDF
def test_legged_gym_layout_and_every_mesh_reference_resolves(exports):
    res = exports["legged_gym"]
    assert f"resources/robots/{NAME}/urdf/{NAME}.urdf" in res.files
    assert f"{NAME}_config.py" in res.files and "README.md" in res.files
    for target, urdf in (("legged_gym", lg_urdf(exports)),
                         ("isaaclab", exports["isaaclab"].out_dir / f"{NAME}/urdf/{NAME}.urdf")):
        names = [m.get("filename") for m in urdf_root(urdf).iter("mesh")]
        assert names, target
        for fn in names:
            assert fn.startswith("../meshes/") and "://" not in fn, fn
            assert (urdf.parent / fn).is_file(), (target, fn)


def test_feet_and_knee_wheels_are_fixed_joints_that_do_not_collapse(exports):
    joints = [j for j in urdf_root(lg_urdf(exports)).iter("joint") if j.get("type") == "fixed"]
    kept = {j.find("child").get("link") for j in joints if j.get("dont_collapse") == "true"}
    assert kept == {f"{leg}_{s}" for leg in LEGS for s in ("FOOT", "KNEE_WHEEL")}


def test_knee_wheels_collide_as_spheres_that_cover_the_tread(exports, design):
    """Only spheres; on the mid plane the union reaches the tread radius everywhere within 1 mm.

    Rings made by the export never reach beyond the tread; the decomposition stage's fitted spheres may
    protrude by their allowance (at most 2 % of the wheel diameter).
    """
    root = urdf_root(lg_urdf(exports))
    R, w = design.wheel_radius_m, design.wheel_width_m
    own = exports["legged_gym"].manifest["knee_collision_source"] == "tread_rings"
    allowance = 0.0 if own else 0.02 * 2 * R
    theta = np.linspace(0, 2 * np.pi, 3601)
    u = np.stack([np.cos(theta), np.zeros_like(theta), np.sin(theta)], axis=1)
    for leg in LEGS:
        link = root.find(f"link[@name='{leg}_KNEE_WHEEL']")
        cols = link.findall("collision")
        assert len(cols) >= 8
        assert all(c.find("geometry/sphere") is not None and len(c.find("geometry")) == 1 for c in cols)
        c = np.array([[float(v) for v in col.find("origin").get("xyz").split()] for col in cols])
        r = np.array([float(col.find("geometry/sphere").get("radius")) for col in cols])
        # farthest reach of the union along each in-plane direction
        cu = c @ u.T                                   # (n, m)
        perp2 = (c ** 2).sum(1)[:, None] - cu ** 2
        reach = np.where(perp2 <= r[:, None] ** 2, cu + np.sqrt(np.maximum(r[:, None] ** 2 - perp2, 0)), -np.inf)
        outer = reach.max(axis=0)
        assert outer.min() >= R - 1.0e-3                        # ripple at most 1 mm
        assert outer.max() <= R + allowance + 1e-9              # no farther out than allowed
        if own:
            assert outer.max() == pytest.approx(R, abs=1e-9)    # the rings touch the tread exactly
        assert np.all(np.abs(c[:, 1]) + r <= w / 2 + allowance + 1e-9)   # within the tread width


def test_urdf_readers_agree_on_masses_and_feet(exports, build, design):
    """yourdfpy and pinocchio read the exported URDF; masses and feet agree with the build's own model."""
    import pinocchio as pin
    import yourdfpy

    path = lg_urdf(exports)
    build_urdf = build.out_dir / build.design_json["files"]["urdf"]
    ref = RobotModel(build_urdf.read_text())
    total = build.design_json["mass"]["total_kg"]
    # link masses: the build's (whose FOOT links already carry the foot module, as in ANYbotics' URDF)
    expect = {name: link.mass_kg for name, link in ref.links.items()}
    for leg in LEGS:
        assert expect[f"{leg}_FOOT"] == pytest.approx(design.foot_mass_kg if design.knee else 0.25, abs=1e-12)
    y = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=True)
    y_mass = {lk.name: (lk.inertial.mass if lk.inertial is not None else 0.0) for lk in y.robot.links}
    assert y_mass.keys() == expect.keys()
    for name, m_kg in expect.items():
        assert y_mass[name] == pytest.approx(m_kg, abs=1e-12), name
    assert min(y_mass.values()) > 0  # no massless link for PhysX to fill in
    assert sum(y_mass.values()) == pytest.approx(total, abs=1e-9)
    # pinocchio (free-flyer root) merges fixed-joint links into the joint bodies: each lower leg must be the
    # same rigid body as in the build (mass, CoM, inertia), whichever link holds the foot
    m = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    m_ref = pin.buildModelFromUrdf(str(build_urdf), pin.JointModelFreeFlyer())
    assert sum(i.mass for i in m.inertias) == pytest.approx(total, abs=1e-9)
    for jn in JOINT_NAMES:
        a, b = m.inertias[m.getJointId(jn)], m_ref.inertias[m_ref.getJointId(jn)]
        assert a.mass == pytest.approx(b.mass, abs=1e-12), jn
        assert np.abs(a.lever - b.lever).max() < 1e-9 and np.abs(a.inertia - b.inertia).max() < 1e-9, jn
    for leg in LEGS:
        kfe = m.inertias[m.getJointId(f"{leg}_KFE")].mass
        assert kfe == pytest.approx(sum(y_mass[f"{leg}_{n}"] for n in ("SHANK", "KNEE_WHEEL", "FOOT")), abs=1e-12)
    data = m.createData()
    pin.framesForwardKinematics(m, data, pin.neutral(m))  # base at the origin, joints at 0
    frames = ref.fk({})
    for leg in LEGS:
        p_ref = frames[f"{leg}_FOOT"][:3, 3]
        p_pin = data.oMf[m.getFrameId(f"{leg}_FOOT")].translation
        p_y = y.get_transform(f"{leg}_FOOT", "base")[:3, 3]
        assert np.abs(p_pin - p_ref).max() < 1e-6 and np.abs(p_y - p_ref).max() < 1e-6, leg


# ---------------------------------------------------------------------------------------------- legged_gym
def _exec_with_stubs(path: Path, mods: dict[str, types.ModuleType]) -> dict:
    """Execute a generated snippet with stand-in modules for the training repo it imports."""
    saved = {n: sys.modules.get(n) for n in mods}
    sys.modules.update(mods)
    try:
        ns: dict = {"__file__": str(path)}
        exec(compile(path.read_text(), str(path), "exec"), ns)
    finally:
        for n, v in saved.items():
            if v is None:
                sys.modules.pop(n, None)
            else:
                sys.modules[n] = v
    return ns


def _load_legged_gym_config(path: Path):
    """Execute the config against a stand-in for legged_gym's base config classes."""
    class _Base:
        pass

    base = types.ModuleType("legged_gym.envs.base.legged_robot_config")

    class LeggedRobotCfg:  # the nested classes the snippet subclasses
        init_state = control = asset = rewards = _Base

    class LeggedRobotCfgPPO:
        runner = _Base

    base.LeggedRobotCfg, base.LeggedRobotCfgPPO = LeggedRobotCfg, LeggedRobotCfgPPO
    mods = {n: types.ModuleType(n) for n in ("legged_gym", "legged_gym.envs", "legged_gym.envs.base")}
    mods[base.__name__] = base
    return _exec_with_stubs(path, mods)


def _isaac_gym_bodies(urdf: ET.Element) -> list[str]:
    """Rigid bodies after legged_gym's collapse_fixed_joints=True: fixed children merge unless dont_collapse."""
    merged = {j.find("child").get("link") for j in urdf.iter("joint")
              if j.get("type") == "fixed" and j.get("dont_collapse") != "true"}
    return [lk.get("name") for lk in urdf.findall("link") if lk.get("name") not in merged]


def test_legged_gym_substring_filters_find_feet_knees_and_only_drives(exports, build):
    res = exports["legged_gym"]
    ns = _load_legged_gym_config(res.out_dir / f"{NAME}_config.py")
    cfg = ns["AnymalCKneeCfg"]
    urdf = urdf_root(lg_urdf(exports))
    bodies = _isaac_gym_bodies(urdf)
    feet = [b for b in bodies if cfg.asset.foot_name in b]
    knees = [b for b in bodies if ns["KNEE_NAME"] in b]
    penalised = {b for name in cfg.asset.penalize_contacts_on for b in bodies if name in b}
    terminate = {b for name in cfg.asset.terminate_after_contacts_on for b in bodies if name in b}
    assert sorted(feet) == sorted(f"{leg}_FOOT" for leg in LEGS)
    assert sorted(knees) == sorted(f"{leg}_KNEE_WHEEL" for leg in LEGS)
    assert not penalised & (set(knees) | set(feet))
    drive_links = {lk.get("name") for lk in urdf.findall("link")
                   if any(c.get("name", "").endswith("_drive") for c in lk.findall("collision"))}
    assert drive_links and drive_links | {"base"} <= penalised   # base and every drive is penalised
    assert terminate == {"base"}
    # asset path and the crawl pose
    file = cfg.asset.file.format(LEGGED_GYM_ROOT_DIR=str(res.out_dir))
    assert Path(file).resolve() == lg_urdf(exports).resolve()
    crawl = build.design_json["poses"]["crawl"]
    assert set(cfg.init_state.default_joint_angles) == set(JOINT_NAMES)
    for j, v in crawl["q_rad"].items():
        assert cfg.init_state.default_joint_angles[j] == pytest.approx(v, abs=1e-9)
    assert cfg.init_state.pos[2] > crawl["base_height_m"]
    assert cfg.asset.collapse_fixed_joints is True and cfg.asset.flip_visual_attachments is False


# ---------------------------------------------------------------------------------------------- Isaac Lab
def test_isaaclab_config_keeps_knee_bodies_and_its_regex_catches_them(exports):
    res = exports["isaaclab"]
    calls: dict = {}

    def recorder(label):
        def make(*args, **kwargs):
            calls.setdefault(label, []).append(kwargs)
            return types.SimpleNamespace(**kwargs)
        return make

    sim = types.ModuleType("isaaclab.sim")
    sim.UrdfFileCfg = recorder("UrdfFileCfg")
    sim.UrdfFileCfg.__dataclass_fields__ = {"collision_type": None}  # Isaac Lab 3.x field set
    jd = recorder("JointDriveCfg")
    jd.PDGainsCfg = recorder("PDGainsCfg")
    sim.UrdfConverterCfg = types.SimpleNamespace(JointDriveCfg=jd)
    art = types.ModuleType("isaaclab.assets.articulation")
    art.ArticulationCfg = recorder("ArticulationCfg")
    art.ArticulationCfg.InitialStateCfg = recorder("InitialStateCfg")
    act = types.ModuleType("isaaclab.actuators")
    act.ImplicitActuatorCfg = recorder("ImplicitActuatorCfg")
    sens = types.ModuleType("isaaclab.sensors")
    sens.ContactSensorCfg = recorder("ContactSensorCfg")
    isaaclab = types.ModuleType("isaaclab")
    isaaclab.sim = sim
    mods = {"isaaclab": isaaclab, "isaaclab.sim": sim, "isaaclab.assets": types.ModuleType("isaaclab.assets"),
            "isaaclab.assets.articulation": art, "isaaclab.actuators": act, "isaaclab.sensors": sens}
    ns = _exec_with_stubs(res.out_dir / f"{NAME}_cfg.py", mods)
    (urdf_kw,) = calls["UrdfFileCfg"]
    assert urdf_kw["merge_fixed_joints"] is False and urdf_kw["collision_type"] == "Convex Hull"
    assert Path(urdf_kw["asset_path"]).is_file()
    assert calls["PDGainsCfg"][0] == {"stiffness": 80.0, "damping": 2.0}
    links = [lk.get("name") for lk in urdf_root(Path(urdf_kw["asset_path"])).findall("link")]
    full = lambda rx: [n for n in links if re.fullmatch(rx, n)]  # noqa: E731  Isaac Lab matches in full
    assert sorted(full(ns["KNEE_BODY_REGEX"])) == sorted(f"{leg}_KNEE_WHEEL" for leg in LEGS)
    assert sorted(full(ns["FOOT_BODY_REGEX"])) == sorted(f"{leg}_FOOT" for leg in LEGS)
    pen = set(full(ns["PENALISED_BODY_REGEX"]))
    assert "base" in pen and not pen & set(full(ns["KNEE_BODY_REGEX"]) + full(ns["FOOT_BODY_REGEX"]))


# ---------------------------------------------------------------------------------------------- MJCF
def test_mjcf_compiles_from_any_cwd_with_the_urdf_mass(exports, tmp_path, monkeypatch):
    import mujoco
    import yourdfpy

    folder = exports["mjcf"].out_dir / NAME
    urdf_mass = sum(lk.inertial.mass for lk in yourdfpy.URDF.load(str(lg_urdf(exports)), load_meshes=False)
                    .robot.links if lk.inertial is not None)
    monkeypatch.chdir(tmp_path)  # nowhere near the export
    for xml in (f"{NAME}.xml", "scene.xml", f"{NAME}_mjx.xml", "scene_mjx.xml"):
        m = mujoco.MjModel.from_xml_path(str(folder / xml))
        assert float(np.sum(m.body_mass)) == pytest.approx(urdf_mass, abs=1e-6), xml
    root = ET.parse(folder / f"{NAME}.xml").getroot()
    assert root.find("compiler").get("meshdir") == "assets"
    files = [mesh.get("file") for mesh in root.iter("mesh")]
    assert files and len({Path(f).name for f in files}) == len(files)
    assert all((folder / "assets" / f).is_file() for f in files)
    assert sorted(p.name for p in (folder / "assets").iterdir()) == sorted(files)


def test_mjcf_is_the_builds_model_physically(exports, build):
    """The XML edits (assets, sites, sensors, position tags) change no mass, inertia, geom or actuator."""
    import mujoco

    a = mujoco.MjModel.from_xml_path(str(exports["mjcf"].out_dir / NAME / f"{NAME}.xml"))
    b = mujoco.MjModel.from_xml_path(str(build.out_dir / build.design_json["files"]["mjcf"]))
    for field in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos", "body_quat", "geom_type",
                  "geom_size", "geom_pos", "geom_quat", "geom_contype", "geom_conaffinity", "geom_friction",
                  "key_qpos", "key_ctrl", "jnt_range", "actuator_gainprm", "actuator_biasprm",
                  "actuator_biastype", "actuator_gaintype", "actuator_forcerange", "actuator_trnid", "opt.timestep"):
        x, y = (getattr(getattr(m, field.split(".")[0]), field.split(".")[1]) if "." in field else getattr(m, field)
                for m in (a, b))
        assert np.array_equal(x, y), field


def test_mjcf_is_menagerie_style_with_playground_sensors(exports):
    import mujoco

    folder = exports["mjcf"].out_dir / NAME
    root = ET.parse(folder / f"{NAME}.xml").getroot()
    assert [e.tag for e in root.find("actuator")] == ["position"] * 12
    vis = root.find(".//default[@class='visual']/geom").attrib
    assert (vis["group"], vis["contype"], vis["conaffinity"]) == ("2", "0", "0")
    assert root.find(".//default[@class='collision']/geom").get("group") == "3"
    m = mujoco.MjModel.from_xml_path(str(folder / "scene.xml"))
    for b in range(1, m.nbody):  # explicit inertials on every body with mass
        body = root.find(f".//body[@name='{m.body(b).name}']")
        assert (body.find("inertial") is not None) == (m.body_mass[b] > 0), m.body(b).name
    assert m.nu == 12 and all(m.actuator(i).name == JOINT_NAMES[i] for i in range(12))
    assert np.all(m.actuator_biastype == mujoco.mjtBias.mjBIAS_AFFINE)  # position servos
    assert np.allclose(m.actuator_biasprm[:, 1], -m.actuator_gainprm[:, 0])
    names = {m.sensor(i).name for i in range(m.nsensor)}
    need = {"imu_acc", "imu_gyro", "upvector", "global_linvel", "global_angvel", "local_linvel"}
    need |= {f"{leg}_{p}_{s}" for leg in LEGS for p in ("foot", "knee") for s in ("touch", "contact", "pos")}
    assert need <= names
    for leg in LEGS:
        assert m.site_bodyid[m.site(f"{leg}_foot").id] == m.body(f"{leg}_FOOT").id
        assert m.site_bodyid[m.site(f"{leg}_knee").id] == m.body(f"{leg}_KNEE_WHEEL").id


def test_mjx_variant_settles_in_the_crawl_pose_on_feet_and_knees_only(exports, design):
    """2 s from the crawl keyframe: every contact is floor vs foot or knee sphere, and they carry the weight."""
    import mujoco

    folder = exports["mjcf"].out_dir / NAME
    m = mujoco.MjModel.from_xml_path(str(folder / "scene_mjx.xml"))
    colliding = {m.geom(g).name for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]}
    assert "floor" in colliding
    assert {n for n in colliding if n != "floor"} == (
        {f"{leg}_foot" for leg in LEGS} | {n for n in colliding if re.fullmatch(r"(LF|RF|LH|RH)_knee_wheel_\d+", n)})
    used = {int(i) for i in m.geom_dataid[m.geom_type == mujoco.mjtGeom.mjGEOM_MESH]}
    assert used == set(range(m.nmesh))  # no collision-only mesh left over
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("crawl").id)
    z0 = d.qpos[2]
    for _ in range(1000):
        mujoco.mj_step(m, d)
    floor = m.geom("floor").id
    contact_bodies = set()
    for c in d.contact[:d.ncon]:
        assert floor in (c.geom1, c.geom2)
        other = c.geom2 if c.geom1 == floor else c.geom1
        contact_bodies.add(m.body(m.geom_bodyid[other]).name)
    assert contact_bodies == {f"{leg}_{s}" for leg in LEGS for s in ("FOOT", "KNEE_WHEEL")}
    support = sum(float(d.sensor(f"{leg}_{p}_touch").data[0]) for leg in LEGS for p in ("foot", "knee"))
    weight = float(np.sum(m.body_mass)) * 9.81
    assert support == pytest.approx(weight, rel=0.05)
    assert 0.05 < d.qpos[2] <= z0 + 1e-3  # settled, not fallen through


# ---------------------------------------------------------------------------------------------- STL
def test_stl_parts_are_print_ready(exports, design, build):
    import trimesh

    from kneedesign.materials import load_materials

    res = exports["stl"]
    h8 = design.hash[:8]
    rows = {r["part"]: r for r in res.manifest["parts"]}
    assert set(rows) == {"knee_bracket", "knee_wheel_cap", "knee_wheel"}
    dens = {k: v.density_kg_m3 for k, v in load_materials().items()}
    parts = build.design_json["mass"]["parts"]
    meshes = {}
    for name, r in rows.items():
        assert r["file"] == f"{name}_{h8}.stl"
        mesh = trimesh.load(res.out_dir / r["file"], force="mesh")
        meshes[name] = mesh
        assert mesh.is_watertight and mesh.is_volume, name
        assert mesh.bounds[0, 2] == pytest.approx(0.0, abs=1e-3)           # on the bed
        flat = mesh.area_faces[np.all(np.abs(mesh.vertices[mesh.faces][:, :, 2]) < 1e-3, axis=1)].sum()
        assert flat == pytest.approx(r["face_area_m2"] * 1e6, rel=1e-3)   # resting on the chosen face [mm^2]
    # millimetres: the wheel spans its diameter, its volume is the build's (mm^3 vs m^3)
    assert max(meshes["knee_wheel"].extents[:2]) == pytest.approx(2000 * design.wheel_radius_m, rel=1e-3)
    assert meshes["knee_wheel"].volume == pytest.approx(parts["knee_wheel"]["volume_m3"] * 1e9, rel=1e-4)
    # bracket + cap is the whole bracket of the robot model
    bracket_kg = sum(meshes[n].volume * 1e-9 * dens[design.bracket_material] for n in ("knee_bracket", "knee_wheel_cap"))
    assert bracket_kg == pytest.approx(parts["knee_bracket"]["mass_kg"], rel=1e-4)
    bom = (res.out_dir / "bom.md").read_text()
    for r in rows.values():
        assert r["file"] in bom and f"{r['mass_kg'] * 1000:.1f}" in bom
    assert "M4" in bom and "integrated in the bracket" in bom and design.bracket_material in bom


# ---------------------------------------------------------------------------------------------- DIR safety
def test_non_empty_dir_is_refused_without_force(tmp_path, capsys, _private_cache):
    from kneedesign.cli import main

    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    rc = main(["export", "--target", "legged_gym", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "not empty" in err[0] and "--force" in err[0]
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    assert main(["export", "--target", "legged_gym", "--out", str(out), "--force", "--quiet"]) == 0
    # --force writes the export beside the user's file and never deletes it
    assert (out / "keep.txt").read_text() == "mine" and (out / f"{NAME}_config.py").is_file()
    # a second forced export replaces the first one's files and still keeps the user's
    first = set(json.loads((out / "export.json").read_text())["files"])
    assert main(["export", "--target", "stl", "--out", str(out), "--force", "--quiet"]) == 0
    now = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    assert (out / "keep.txt").read_text() == "mine"
    assert not (first - set(json.loads((out / "export.json").read_text())["files"])) & now


def test_forced_export_refuses_to_overwrite_a_user_file(tmp_path, capsys, _private_cache):
    from kneedesign.cli import main

    out = tmp_path / "out"
    out.mkdir()
    (out / "README.md").write_text("my notes")
    rc = main(["export", "--target", "legged_gym", "--out", str(out), "--force", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "README.md" in err[0]
    assert [p.name for p in out.iterdir()] == ["README.md"] and (out / "README.md").read_text() == "my notes"


@pytest.mark.parametrize("existing", [False, True], ids=["new-dir", "forced-replace"])
def test_a_failing_export_leaves_nothing_half_written(tmp_path, monkeypatch, design, existing, _private_cache):
    from kneedesign.export import common, legged_gym

    out = tmp_path / "out"
    if existing:
        out.mkdir()
        (out / "keep.txt").write_text("mine")

    def boom(*a, **k):
        raise RuntimeError("simulated failure while writing the config")

    monkeypatch.setattr(legged_gym, "config_text", boom)
    with pytest.raises(RuntimeError, match="simulated"):
        common.export_design(design, "legged_gym", out, force=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == (["out"] if existing else [])
    if existing:
        assert [p.name for p in out.iterdir()] == ["keep.txt"] and (out / "keep.txt").read_text() == "mine"


def test_manifest_names_the_design(exports, design):
    for target, res in exports.items():
        man = json.loads((res.out_dir / "export.json").read_text())
        assert man["target"] == target and man["design_hash"] == design.hash
        assert set(man["files"]) | {"export.json"} == set(res.files)
        assert all((res.out_dir / f).is_file() for f in res.files)
        assert math.isclose(man["params"]["shin_tilt_deg"], design.shin_tilt_deg)


def test_stock_robot_exports_with_a_custom_name(tmp_path, _private_cache):
    """knee = false: feet only, no knee wheels; the robot name carries through file names and models."""
    import mujoco

    from kneedesign.errors import GeometryError
    from kneedesign.export.common import export_design

    d = load_design("stock")
    lg = export_design(d, "legged_gym", tmp_path / "lg", name="anymal_stock")
    urdf = urdf_root(lg.out_dir / "resources/robots/anymal_stock/urdf/anymal_stock.urdf")
    assert urdf.get("name") == "anymal_stock"
    bodies = _isaac_gym_bodies(urdf)
    ns = _load_legged_gym_config(lg.out_dir / "anymal_stock_config.py")
    assert len([b for b in bodies if ns["AnymalStockCfg"].asset.foot_name in b]) == 4
    assert not [b for b in bodies if ns["KNEE_NAME"] in b]
    mj = export_design(d, "mjcf", tmp_path / "mj", name="anymal_stock")
    m = mujoco.MjModel.from_xml_path(str(mj.out_dir / "anymal_stock/scene_mjx.xml"))
    colliding = {m.geom(g).name for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]}
    assert colliding == {"floor"} | {f"{leg}_{p}" for leg in LEGS for p in ("foot", "shank_top")}
    with pytest.raises(GeometryError, match="no parts to print"):
        export_design(d, "stl", tmp_path / "stl")
    assert not (tmp_path / "stl").exists()

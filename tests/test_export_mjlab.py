"""`kneedesign export --target mjlab`: the package's files, read without mjlab (it is not installed here).

What mjlab itself does with them (tasks created, settle, PPO, ONNX) is checked by
scripts/check_mjlab_roundtrip.sh in its own venv. Here: the robot file parses under the installed mujoco and
uses nothing mujoco 3.11 lacks, keeps the design's mass under any inertia setting, carries the names and
sensors the tasks use; the constants say what the design says; the policy spec's layout is the actor's;
giim.py equals kneedesign.stability when torch is importable.
"""

from __future__ import annotations

import ast
import importlib.util
import math
import re
import sys
import tomllib
import types
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from kneedesign.describe.model import JOINT_NAMES, LEGS
from kneedesign.params import load_design

NAME = "anymal_c_knee"


@pytest.fixture(scope="module")
def design():
    return load_design("paper")


@pytest.fixture(scope="module")
def export(paper_exports):
    return paper_exports["mjlab"]


@pytest.fixture(scope="module")
def robot_xml(export) -> Path:
    return export.out_dir / NAME / f"{NAME}.xml"


@pytest.fixture(scope="module")
def model(robot_xml):
    import mujoco

    return mujoco.MjModel.from_xml_path(str(robot_xml))


def _names(model, obj) -> list[str]:
    import mujoco

    n = {mujoco.mjtObj.mjOBJ_BODY: model.nbody, mujoco.mjtObj.mjOBJ_GEOM: model.ngeom,
         mujoco.mjtObj.mjOBJ_SENSOR: model.nsensor}[obj]
    return [mujoco.mj_id2name(model, obj, i) or "" for i in range(n)]


# ------------------------------------------------------------------------------------------ layout
def test_layout_and_manifest(export, design):
    files = set(export.files)
    for f in (f"{NAME}/{NAME}.xml", f"{NAME}/{NAME}_constants.py", f"{NAME}/tasks.py", f"{NAME}/giim.py",
              f"{NAME}/__init__.py", "train.py", "play.py", "policy_spec.toml", "README.md", "export.json"):
        assert f in files, f
    man = export.manifest
    assert man["task_ids"] == ["Kneedesign-Velocity-Flat-AnymalCKnee", "Kneedesign-Velocity-Slope-AnymalCKnee"]
    assert man["collision"] == "spheres" and man["observation_size"] == 48
    meshes = [m.get("file") for m in ET.parse(export.out_dir / NAME / f"{NAME}.xml").getroot().iter("mesh")]
    assert meshes and all((export.out_dir / NAME / "assets" / f).is_file() for f in meshes)
    assert len(set(meshes)) == len(meshes) and all(f.endswith(f"_{design.hash[:8]}.stl") for f in meshes)


def test_the_package_imports_mjlab_and_never_kneedesign(export):
    for f in sorted((export.out_dir / NAME).glob("*.py")) + [export.out_dir / "train.py", export.out_dir / "play.py"]:
        tree = ast.parse(f.read_text(), str(f))
        mods = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        mods |= {n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.level == 0}
        assert not any(m.split(".")[0] == "kneedesign" for m in mods), (f.name, mods)
        if f.name in ("tasks.py", f"{NAME}_constants.py", "train.py", "play.py"):
            assert any(m.split(".")[0] == "mjlab" for m in mods), f.name


# -------------------------------------------------------------------------------------- robot file
def test_robot_file_is_the_robot_only_with_the_design_mass(robot_xml, model, export, paper_build):
    import mujoco

    root = ET.parse(robot_xml).getroot()
    for tag in ("option", "size", "keyframe", "actuator"):
        assert root.find(tag) is None, tag
    assert not [g for g in root.iter("geom") if g.get("type") == "plane"]
    assert root.find("compiler").get("inertiafromgeom") == "false"
    assert model.nu == 0 and model.nkey == 0
    assert int(np.sum(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)) == 1 and model.njnt == 13
    total = paper_build.design_json["mass"]["total_kg"]
    assert float(np.sum(model.body_mass)) == pytest.approx(total, abs=1e-6)
    assert export.manifest["total_mass_kg"] == pytest.approx(total, abs=1e-6)


def test_mass_survives_a_writer_that_drops_inertiafromgeom(robot_xml, paper_build):
    """mujoco 3.11's MjSpec.to_xml drops inertiafromgeom="false" (the issue's prototype: +4 x 0.113 kg of foot
    spheres). With every geom class massless, the default "auto" gives the same mass."""
    import mujoco

    total = paper_build.design_json["mass"]["total_kg"]
    text = robot_xml.read_text()
    assert ' inertiafromgeom="false"' in text
    spec = mujoco.MjSpec.from_string(text.replace(' inertiafromgeom="false"', ""))
    spec.meshdir = str(robot_xml.parent / "assets")
    assert float(np.sum(spec.compile().body_mass)) == pytest.approx(total, abs=1e-6)
    for cls in ET.parse(robot_xml).getroot().iter("default"):
        g = cls.find("geom")
        if cls.get("class") in ("visual", "collision"):
            assert g.get("density") == "0", cls.get("class")


def test_no_syntax_that_mujoco_3_11_lacks(robot_xml, paper_build):
    """The file passes 3.11's schema and keyword table; the check does catch the build's own 4.x MJCF,
    whose `<general input="pos">` is what 3.11 refuses ("invalid keyword: 'pos'")."""
    from kneedesign.export.mjcf_schema import check_mjcf, parse_schema
    from kneedesign.export.mjcf_schema_3_11 import SCHEMA_TEXT
    from kneedesign.export.mjlab import schema_problems

    assert schema_problems(ET.parse(robot_xml).getroot()) == []
    build_mjcf = ET.parse(paper_build.out_dir / paper_build.design_json["files"]["mjcf"]).getroot()
    assert any("<general input='pos'>" in p for p in schema_problems(build_mjcf))
    s311 = parse_schema(SCHEMA_TEXT)
    new_in_4 = ET.fromstring('<mujoco><option fricmix="1"/><worldbody><body><geom castshadow="false"/></body>'
                             '</worldbody></mujoco>')
    assert check_mjcf(new_in_4, s311) == ["mujoco/option: unknown attribute 'fricmix'",
                                          "mujoco/worldbody/body/geom: unknown attribute 'castshadow'"]
    nested = ET.fromstring('<mujoco><default><default class="a"><geom size="1"/></default></default>'
                           '<worldbody><body><body><geom size="1"/></body></body></worldbody></mujoco>')
    assert check_mjcf(nested, s311) == []


def test_names_groups_and_collision_regexes(robot_xml, model, export):
    """Bodies match `.*_FOOT` / `.*_KNEE_WHEEL` in full; every collision geom falls in exactly one contact
    group under mjlab's prefix match, visual geoms in none; base and drive groups are what kneedesign's
    engine counts as failure contacts."""
    import mujoco

    from kneedesign.export import mjlab as mx
    from kneedesign.sim.contacts import classify_geoms

    bodies = _names(model, mujoco.mjtObj.mjOBJ_BODY)
    assert sorted(b for b in bodies if re.fullmatch(mx.FOOT_BODY_REGEX, b)) == sorted(f"{leg}_FOOT" for leg in LEGS)
    assert sorted(b for b in bodies if re.fullmatch(mx.KNEE_BODY_REGEX, b)) == sorted(f"{leg}_KNEE_WHEEL" for leg in LEGS)
    groups = {"base": mx.BASE_GEOM_REGEX, "drive": mx.DRIVE_GEOM_REGEX, "thigh": mx.THIGH_GEOM_REGEX,
              "knee": mx.KNEE_GEOM_REGEX, "foot": mx.FOOT_GEOM_REGEX}
    by_class = {g.get("name"): g.get("class") for g in ET.parse(robot_xml).getroot().iter("geom")}
    geoms = _names(model, mujoco.mjtObj.mjOBJ_GEOM)
    collides = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    base_like = classify_geoms(model).base
    counts = dict.fromkeys(groups, 0)
    for i, name in enumerate(geoms):
        hits = [k for k, rx in groups.items() if re.match(rx, name)]
        if collides[i]:
            assert len(hits) == 1 and by_class[name] == hits[0], (name, hits, by_class[name])
            assert (hits[0] in ("base", "drive")) == bool(base_like[i]), name
            counts[hits[0]] += 1
        else:
            assert hits == [] and name.endswith("_visual"), name
    # the manifest counts what the model has: one foot sphere and two drive geoms per leg, the stock base's 13,
    # the knee parts' spheres (the decomposition's, so not a fixed number)
    assert export.manifest["contact_groups"] == counts
    assert (counts["foot"], counts["drive"], counts["thigh"], counts["base"]) == (4, 8, 8, 13) and counts["knee"] > 100


def test_spheres_and_hulls_collide_the_knee_differently_with_one_mass(tmp_path, design, robot_xml, model,
                                                                       _private_cache):
    import mujoco

    from kneedesign.export.common import export_design

    hulls = export_design(design, "mjlab", tmp_path / "hulls", collision="hulls")
    mh = mujoco.MjModel.from_xml_path(str(hulls.out_dir / NAME / f"{NAME}.xml"))
    assert float(np.sum(mh.body_mass)) == pytest.approx(float(np.sum(model.body_mass)), abs=1e-9)

    def knee_types(m):
        body = np.array(_names(m, mujoco.mjtObj.mjOBJ_BODY))[m.geom_bodyid]
        on_knee = np.array([bool(re.search(r"_(SHANK|KNEE_WHEEL)$", b)) for b in body])
        col = (m.geom_contype != 0) | (m.geom_conaffinity != 0)
        return set(m.geom_type[on_knee & col].tolist())

    assert knee_types(model) == {mujoco.mjtGeom.mjGEOM_SPHERE}
    assert knee_types(mh) == {mujoco.mjtGeom.mjGEOM_MESH}
    assert hulls.manifest["collision"] == "hulls"


def test_velocity_task_sensors_read_the_base_state(model):
    """imu_lin_vel / imu_ang_vel are the base velocities in the base frame, root_angmom the subtree angular
    momentum, subtree_com the CoG, <LEG>_foot_linacc the foot accelerations: checked on a moving state
    against MuJoCo's own data and the policy spec's reference builder."""
    import mujoco

    from kneedesign.export.policy_spec import rotation_wxyz as _rotation_wxyz

    d = mujoco.MjData(model)
    rng = np.random.default_rng(3)
    d.qpos[3:7] = [math.cos(0.3), 0.0, math.sin(0.3) * 0.6, math.sin(0.3) * 0.8]
    d.qvel[:] = rng.uniform(-1, 1, model.nv)
    mujoco.mj_forward(model, d)
    read = {n: d.sensor(n).data.copy() for n in ("imu_lin_vel", "imu_ang_vel", "root_angmom", "subtree_com")}
    rot = _rotation_wxyz(d.qpos[3:7])
    np.testing.assert_allclose(read["imu_lin_vel"], rot.T @ d.qvel[0:3], atol=1e-10)
    np.testing.assert_allclose(read["imu_ang_vel"], d.qvel[3:6], atol=1e-10)
    np.testing.assert_allclose(read["subtree_com"], d.subtree_com[1], atol=1e-12)
    names = _names(model, mujoco.mjtObj.mjOBJ_SENSOR)
    assert all(f"{leg}_foot_linacc" in names for leg in LEGS)
    assert model.sensor(names.index("root_angmom")).type == mujoco.mjtSensor.mjSENS_SUBTREEANGMOM


def test_crawl_settles_on_feet_and_knees_in_kneedesign(export, paper_build):
    """kneedesign's own settle (the value mjlab must match within 1 cm): 4 feet and 4 knee wheels down, no
    base contact, positive GIIM, the base within 1 cm of the design's geometric resting height."""
    s = export.manifest["crawl_settled"]
    assert (s["foot_contacts"], s["knee_contacts"], s["base_contact"]) == (4, 4, False)
    assert s["giim_rad"] > 0
    assert abs(s["base_height_m"] - paper_build.design_json["poses"]["crawl"]["base_height_m"]) < 0.01


# --------------------------------------------------------------------------------------- constants
def _recorder(calls: dict, label: str):
    def make(*args, **kwargs):
        calls.setdefault(label, []).append(kwargs)
        return types.SimpleNamespace(**kwargs)
    return make


def _exec_constants(path: Path) -> tuple[dict, dict]:
    """Execute <name>_constants.py against stand-ins for the mjlab classes it uses."""
    calls: dict = {}
    act = types.ModuleType("mjlab.actuator")
    act.BuiltinPositionActuatorCfg = _recorder(calls, "position")
    act.DcMotorActuatorCfg = _recorder(calls, "dc")
    ent = types.ModuleType("mjlab.entity")
    ent.EntityCfg = _recorder(calls, "entity")
    ent.EntityCfg.InitialStateCfg = _recorder(calls, "init")
    ent.EntityArticulationInfoCfg = _recorder(calls, "articulation")
    sc = types.ModuleType("mjlab.utils.spec_config")
    sc.CollisionCfg = _recorder(calls, "collision")
    mods = {"mjlab": types.ModuleType("mjlab"), "mjlab.actuator": act, "mjlab.entity": ent,
            "mjlab.utils": types.ModuleType("mjlab.utils"), "mjlab.utils.spec_config": sc}
    saved = {n: sys.modules.get(n) for n in mods}
    sys.modules.update(mods)
    try:
        ns: dict = {"__file__": str(path), "__name__": "constants"}
        exec(compile(path.read_text(), str(path), "exec"), ns)
    finally:
        for n, v in saved.items():
            sys.modules.pop(n, None) if v is None else sys.modules.__setitem__(n, v)
    return ns, calls


def test_constants_say_what_the_design_says(export, design, paper_build, model):
    import mujoco

    ns, calls = _exec_constants(export.out_dir / NAME / f"{NAME}_constants.py")
    dj = paper_build.design_json
    assert ns["DESIGN_HASH"] == design.hash and ns["TOTAL_MASS_KG"] == dj["mass"]["total_kg"]
    assert float(np.sum(ns["get_spec"]().compile().body_mass)) == pytest.approx(dj["mass"]["total_kg"], abs=1e-6)
    assert ns["JOINT_NAMES"] == JOINT_NAMES and ns["TASK_NAME"] == "AnymalCKnee"
    (pos,) = calls["position"]
    assert (pos["stiffness"], pos["damping"], pos["effort_limit"]) == (design.actuator_kp, design.actuator_kv, 80.0)
    dc = ns["dc_motor_actuator"]()
    assert (dc.saturation_effort, dc.velocity_limit, dc.stiffness) == (80.0, 7.5, 80.0)
    crawl, stand = dj["poses"]["crawl"], dj["poses"]["stand"]
    assert ns["CRAWL"].joint_pos == crawl["q_rad"] and ns["STAND"].joint_pos == stand["q_rad"]
    assert ns["CRAWL"].pos[2] == pytest.approx(crawl["base_height_m"] + 0.01)
    assert ns["DEFAULT_INIT_STATE"] is ns["CRAWL"]
    cfg = ns["get_robot_cfg"]()
    assert cfg.init_state is ns["CRAWL"] and cfg.articulation.actuators == (ns["POSITION_ACTUATOR"],)
    # the collision cfg's patterns (prefix match, as mjlab's filter_exp) reach every collision geom
    (col,) = calls["collision"]
    geoms = _names(model, mujoco.mjtObj.mjOBJ_GEOM)
    collides = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    matched = [any(re.match(rx, n) for rx in col["geom_names_expr"]) for n in geoms]
    assert matched == collides.tolist()
    assert ns["FOOT_GEOMS"] == tuple(f"{leg}_foot" for leg in LEGS)


# ------------------------------------------------------------------------------------- policy spec
def _actor_terms(tasks_py: Path) -> list[str]:
    """The keys of the `actor = {...}` dict in tasks.py, in order."""
    for node in ast.walk(ast.parse(tasks_py.read_text())):
        if isinstance(node, ast.Assign) and getattr(node.targets[0], "id", None) == "actor":
            return [k.value for k in node.value.keys]
    raise AssertionError("no actor dict in tasks.py")


def test_policy_spec_layout_is_the_actors(export, paper_build):
    from kneedesign.export.mjlab import OBSERVATIONS
    from kneedesign.export.policy_spec import read_policy_spec

    from kneedesign.export.policy_spec import MJLAB_TERM_NAMES

    spec = read_policy_spec(export.out_dir / "policy_spec.toml")
    assert spec["control_hz"] == 50 and spec["history"] == 1 and spec["action_scale"] == 0.5
    assert spec["last_action_feedback"] is True and spec["clip_observations"] >= 1e6
    assert tuple(spec["joint_order"]) == JOINT_NAMES
    assert spec["default_joint_pos_rad"] == paper_build.design_json["poses"]["crawl"]["q_rad"]
    terms = [o["term"] for o in spec["observation"]]
    assert terms == [MJLAB_TERM_NAMES[t] for t in _actor_terms(export.out_dir / NAME / "tasks.py")]
    assert set(spec) == {"name", "control_hz", "history", "action_scale", "last_action_feedback",
                         "clip_observations", "clip_actions", "joint_order", "default_joint_pos_rad", "observation"}
    assert all(set(o) <= {"term", "scale", "clip"} for o in spec["observation"])
    assert sum(t.size for t in OBSERVATIONS) == 48


def test_policy_observation_of_known_states(export, paper_build):
    """Hand-computed: level and still in the crawl pose; yawed +90 deg moving +x in the world."""
    from kneedesign.export.policy_spec import policy_observation, read_policy_spec

    spec = read_policy_spec(export.out_dir / "policy_spec.toml")
    q0 = np.array([spec["default_joint_pos_rad"][j] for j in JOINT_NAMES])
    act, cmd = np.linspace(-0.5, 0.5, 12), np.array([0.3, 0.0, -0.2])
    obs = policy_observation(spec, np.r_[0, 0, 0.1, 1, 0, 0, 0, q0], np.zeros(18), act, cmd)
    np.testing.assert_allclose(obs, np.r_[0, 0, 0, 0, 0, 0, 0, 0, -1, np.zeros(24), act, cmd], atol=1e-15)
    c = s = math.sqrt(0.5)  # yaw +90 deg: base x = world y
    qvel = np.r_[1.0, 0, 0, 0, 0, 0.5, np.full(12, 0.1)]
    obs = policy_observation(spec, np.r_[0, 0, 0.1, c, 0, 0, s, q0 + 0.2], qvel, act, cmd)
    np.testing.assert_allclose(obs[0:3], [0, -1, 0], atol=1e-12)  # world +x is the base's -y
    np.testing.assert_allclose(obs[3:6], [0, 0, 0.5], atol=1e-12)
    np.testing.assert_allclose(obs[6:9], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(obs[9:21], 0.2, atol=1e-12)
    np.testing.assert_allclose(obs[21:33], 0.1, atol=1e-12)


def test_the_engines_policy_reader_builds_the_same_vector(export):
    """When the closed-loop engine's policy hook is present (issue 14), it parses the spec and builds the same
    observation vector as the reference builder from the same state."""
    if importlib.util.find_spec("kneedesign.sim.policy") is None:
        pytest.skip("kneedesign.sim.policy (the engine issue's policy hook) is not in this tree yet")
    from kneedesign.export.policy_spec import policy_observation, read_policy_spec, rotation_wxyz
    from kneedesign.sim.control import Observation
    from kneedesign.sim.policy import load_policy_spec, observation_vector

    path = export.out_dir / "policy_spec.toml"
    raw, spec = read_policy_spec(path), load_policy_spec(path)
    rng = np.random.default_rng(5)
    qpos = np.r_[0, 0, 0.1, rng.normal(size=4), rng.normal(size=12)]
    qvel, act, cmd = rng.normal(size=18), rng.normal(size=12), rng.normal(size=3)
    rot = rotation_wxyz(qpos[3:7])
    b = lambda v: np.asarray(v, float)[None]  # noqa: E731
    obs = Observation(time_s=np.zeros(1), base_pos_m=b(qpos[:3]), base_quat_wxyz=b(qpos[3:7] / np.linalg.norm(qpos[3:7])),
                      base_lin_vel_w_m_s=b(qvel[:3]), base_ang_vel_w_rad_s=b(rot @ qvel[3:6]),
                      base_lin_vel_b_m_s=b(rot.T @ qvel[:3]), base_ang_vel_b_rad_s=b(qvel[3:6]),
                      projected_gravity_b=b(rot.T @ [0, 0, -1.0]), joint_pos_rad=b(qpos[7:]), joint_vel_rad_s=b(qvel[6:]),
                      foot_contact=np.zeros((1, 4), bool), knee_contact=np.zeros((1, 4), bool),
                      foot_force_n=np.zeros((1, 4)), knee_force_n=np.zeros((1, 4)), command=b(cmd),
                      last_targets_rad=b(qpos[7:]), joint_names=JOINT_NAMES)
    perm = np.array([JOINT_NAMES.index(j) for j in spec.joint_order])
    np.testing.assert_allclose(observation_vector(spec, obs, perm, b(act))[0],
                               policy_observation(raw, qpos, qvel, act, cmd), atol=1e-12)


# -------------------------------------------------------------------------------------------- giim
def _torch():
    if importlib.util.find_spec("torch") is None:
        pytest.skip("torch is not installed in this venv (giim.py is torch; scripts/check_mjlab_roundtrip.sh "
                    "runs it in mjlab's venv)")
    import torch

    return torch


def _giim_module():
    path = Path(__file__).resolve().parents[1] / "kneedesign/export/mjlab_template/giim.py"
    spec = importlib.util.spec_from_file_location("kneedesign_mjlab_giim", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _shared_cases():
    """(contacts, com, gia) sets: random, two contacts, collinear, duplicates, one contact, none, tilted GIA."""
    rng = np.random.default_rng(11)
    g = np.array([0.0, 0.0, -9.81])
    cases = []
    for _ in range(60):
        n = int(rng.integers(0, 10))
        c = rng.normal(size=(n, 3)) * [0.4, 0.3, 0.02] - [0, 0, 0.1]
        cases.append((c, rng.normal(size=3) * 0.03, g + rng.normal(size=3) * 4))
    sq = np.array([[0.3, 0.2, -0.1], [-0.3, 0.2, -0.1], [-0.3, -0.2, -0.1], [0.3, -0.2, -0.1]])
    cases += [(sq[:2], np.zeros(3), g), (np.array([[0, 0, -0.1], [0.1, 0, -0.1], [0.2, 0, -0.1]]), np.zeros(3), g),
              (np.r_[sq, sq + 1e-4], np.zeros(3), g), (sq[:1], np.zeros(3), g), (np.zeros((0, 3)), np.zeros(3), g),
              (sq, np.zeros(3), np.array([6.0, 0.0, -7.0])), (sq, np.zeros(3), np.zeros(3))]
    return cases


def test_giim_torch_equals_kneedesign_margins():
    torch = _torch()
    from kneedesign.stability import margins

    giim = _giim_module()
    cases = _shared_cases()
    n = max(len(c) for c, _, _ in cases)
    pts = np.zeros((len(cases), n, 3))
    valid = np.zeros((len(cases), n), bool)
    for b, (c, _, _) in enumerate(cases):
        pts[b, :len(c)], valid[b, :len(c)] = c, True
    com = np.array([c for _, c, _ in cases])
    gia = np.array([a for _, _, a in cases])
    got = giim.margins(torch.tensor(pts), torch.tensor(valid), torch.tensor(com), torch.tensor(gia))
    for b, (c, cm, a) in enumerate(cases):
        ref = margins(c, cm, a)
        for f in ("giim", "giam", "reward"):
            assert float(getattr(got, f)[b]) == pytest.approx(getattr(ref, f), abs=1e-9), (b, f)


# ------------------------------------------------------------------------------------------- CLI
def test_collision_option_is_checked_before_anything_is_written(tmp_path, capsys, _private_cache):
    from kneedesign.cli import main

    out = tmp_path / "out"
    rc = main(["export", "--target", "mjcf", "--collision", "hulls", "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--collision" in err[0] and "mjlab" in err[0]
    assert not out.exists() and list(tmp_path.iterdir()) == []
    with pytest.raises(SystemExit) as exc:
        main(["export", "--target", "mjlab", "--collision", "cubes", "--out", str(out)])
    assert exc.value.code == 2 and not out.exists()


def test_template_files_parse_and_train_py_registers_first(export):
    for f in ("tasks.py", "giim.py", "__init__.py", f"{NAME}_constants.py", "../play.py"):
        ast.parse((export.out_dir / NAME / f).read_text())
    train = (export.out_dir / "train.py").read_text()
    assert train.index(f"import {NAME}") < train.index("from mjlab.scripts.train import main")
    spec = tomllib.loads((export.out_dir / "policy_spec.toml").read_text())
    readme = (export.out_dir / "README.md").read_text()
    assert "Kneedesign-Velocity-Slope-AnymalCKnee" in readme and "policy_spec.toml" in readme
    assert spec["joint_order"][0] == "LF_HAA"


# ------------------------------------------------------------------ legged_gym / Isaac Lab additions
def test_legged_gym_and_isaaclab_get_the_giim_reward_and_their_policy_specs(tmp_path, _private_cache, design):
    from kneedesign.export.common import export_design
    from kneedesign.export.policy_spec import policy_observation, read_policy_spec

    template = (Path(__file__).resolve().parents[1] / "kneedesign/export/mjlab_template/giim.py").read_text()
    q0 = None
    for target in ("legged_gym", "isaaclab"):
        res = export_design(design, target, tmp_path / target)
        assert (res.out_dir / "giim.py").read_text() == template
        readme = (res.out_dir / "README.md").read_text()
        assert "GIIM reward" in readme and "Not run here" in readme and "0.1" in readme
        spec = read_policy_spec(res.out_dir / "policy_spec.toml")
        assert sorted(spec["joint_order"]) == sorted(JOINT_NAMES) and spec["control_hz"] == 50
        terms = [o["term"] for o in spec["observation"]]
        assert terms == ["base_lin_vel", "base_ang_vel", "projected_gravity", "commands", "dof_pos", "dof_vel",
                         "actions"], target
        q0 = np.array([spec["default_joint_pos_rad"][j] for j in JOINT_NAMES])
        qvel = np.r_[1.0, 0, 0, 0, 0, 0.4, np.full(12, 2.0)]
        obs = policy_observation(spec, np.r_[0, 0, 0.1, 1, 0, 0, 0, q0], qvel, np.zeros(12), [0.4, -0.2, 0.3])
        assert obs.shape == (48,)
        if target == "legged_gym":  # lin vel x2, ang vel x0.25, commands x(2, 2, 0.25), dof vel x0.05
            np.testing.assert_allclose(obs[[0, 5, 9, 10, 11, 24]], [2.0, 0.1, 0.8, -0.4, 0.075, 0.1], atol=1e-12)
            assert "action_scale = 0.5" in (res.out_dir / f"{NAME}_config.py").read_text()
            urdf = res.out_dir / f"resources/robots/{NAME}/urdf/{NAME}.urdf"
            order = [j.get("name") for j in ET.parse(urdf).getroot().findall("joint") if j.get("name") in JOINT_NAMES]
            assert spec["joint_order"] == order
        else:
            assert spec["joint_order"][:4] == ["LF_HAA", "LH_HAA", "RF_HAA", "RH_HAA"]
            np.testing.assert_allclose(obs[[0, 5, 9, 10, 11, 24]], [1.0, 0.4, 0.4, -0.2, 0.3, 2.0], atol=1e-12)

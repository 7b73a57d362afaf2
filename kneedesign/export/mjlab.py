"""mjlab export: a self-contained training package for mjlab 1.6 (Isaac Lab's manager API on MuJoCo Warp).

    DIR/<name>/<name>.xml            robot only (no floor, option, keyframe, actuator); explicit inertials
                                     (inertiafromgeom="false" and zero-density geoms); mujoco 3.11 and 4.x
    DIR/<name>/assets/<part>_<hash8>.stl
    DIR/<name>/<name>_constants.py   get_spec(), actuator cfgs, STAND / CRAWL initial states, collision cfg,
                                     mass and design hash
    DIR/<name>/tasks.py, giim.py     the velocity tasks (paper's training design) and the eq. 4 reward (torch)
    DIR/<name>/__init__.py           registers Kneedesign-Velocity-{Flat,Slope}-<Name> on import
    DIR/train.py, play.py            launchers: register the tasks, then mjlab's train / play entry point
    DIR/policy_spec.toml             observation / action layout of the trained ONNX policy
    DIR/README.md

The package imports mjlab and never kneedesign. `tasks.py`, `giim.py` and `train.py` are copied verbatim
from `kneedesign/export/mjlab_template/`; everything design-specific lives in the generated constants.

Robot file. Derived from the build's MJCF by XML edits (every number keeps the build's precision):
- `<option>`, `<size>`, `<keyframe>` and `<actuator>` go: mjlab brings its terrain, options and actuators,
  and a keyframe would silently replace the entity's initial state.
- Collision (`collision` = "spheres", default): the training URDF's collision set, i.e. the build's
  primitives plus the knee parts as spheres (the legged_gym / Isaac Lab exports collide the same set);
  "hulls": the build's MJCF collision (knee parts as convex hulls).
- Default classes name the contact groups: `base` (base body), `drive` (HFE/KFE drive housings), `thigh`,
  `knee` (bracket, shin, wheel), `foot`; base-body geoms are renamed `base_*` so one regex finds them.
- Sensors `imu_lin_vel` (velocimeter), `imu_ang_vel` (gyro) at site `imu`, `root_angmom` (subtree angular
  momentum of `base`) for mjlab's velocity task, `subtree_com` (the robot's CoG, for the GIIM reward) and
  `<LEG>_foot_linacc` (world linear acceleration of each foot site) for the foot z-acceleration penalty.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Mapping

from .. import __version__
from ..build import BuildResult
from ..describe.model import JOINT_NAMES, LEGS
from ..errors import GeometryError, ParameterError
from ..fsutil import write_text
from ..geometry.parts import SHANK_LINK, WHEEL_LINK, WHEEL_PART, link_parts
from ..params import Design
from ..results import PoseRecord, Poses
from ..sim.engine import Case, Posture, run_cases
from .common import camel
from .mjcf import copy_meshes
from .mjcf_schema import check_mjcf, parse_schema
from .mjcf_schema_3_11 import SCHEMA_TEXT
from .policy_spec import MJLAB_OBSERVATIONS, spec_text
from .spheres import from_urdf_link, tread_rings

COLLISION_CHOICES = ("spheres", "hulls")
TASK_IDS = ("Kneedesign-Velocity-Flat-{Name}", "Kneedesign-Velocity-Slope-{Name}")
TEMPLATE_DIR = Path(__file__).with_name("mjlab_template")
TEMPLATE_FILES = ("tasks.py", "giim.py")
#: the build's total mass must survive the edits within this [kg]
MASS_TOL_KG = 1e-6
#: ANYdrive limits (robot_description/sources/anymal_c_facts.yaml: effort 80 N m, ANYbotics URDF velocity 7.5 rad/s)
EFFORT_LIMIT_NM, VELOCITY_LIMIT_RAD_S = 80.0, 7.5
#: DC-motor gains that keep the DC model stable at mjlab's 5 ms step (legged_gym's ANYmal C gains)
DC_STIFFNESS, DC_DAMPING = 80.0, 2.0
#: initial states spawn this far above the pose's resting height [m]
SPAWN_DROP_M = 0.01
#: kneedesign's own settle of the crawl pose (flat floor, exported robot, position servos) [s]
SETTLE_S = 1.0
#: mjlab's velocity task: physics step [s] and decimation (policy at 50 Hz)
SIM_DT_S, DECIMATION = 0.005, 4
#: samples (policy steps) at the end of the settle over which a support's contact is judged (as the round trip's)
SETTLE_WINDOW = 5
#: action = (target - default) / ACTION_SCALE (mjlab's default; legged_gym's ANYmal uses 0.5 too)
ACTION_SCALE = 0.5

# Geom-name regexes of the robot file: anchored with $ (mjlab's CollisionCfg matches by prefix, ContactMatch
# in full) and never matching a visual geom (`<name>_visual`), which must not collide
_NOT_VISUAL = r"(?!.*_visual$)"
BASE_GEOM_REGEX = _NOT_VISUAL + r"base_.*$"
DRIVE_GEOM_REGEX = r".*_(HFE|KFE)_drive$"
THIGH_GEOM_REGEX = _NOT_VISUAL + r".*_thigh_.*$"
#: knee geoms: the parts of the SHANK and KNEE_WHEEL links (geometry.parts), and the stock shank's
KNEE_GEOM_REGEX = _NOT_VISUAL + r".*_(" + "|".join(link_parts(SHANK_LINK) + link_parts(WHEEL_LINK)) + r"|shank)_.*$"
FOOT_GEOM_REGEX = r".*_foot$"
FOOT_BODY_REGEX = ".*_FOOT"
KNEE_BODY_REGEX = ".*_KNEE_WHEEL"

#: keyword values (element, attribute) -> values that the robot file uses, each verified to parse in mujoco
#: 3.11.0 (scripts/mjlab_roundtrip.py re-checks the compiler's under 3.11). Any other bare-word value of an
#: attribute outside NAME_ATTRS is refused as unverified: 4.x added keywords (e.g. `<general input="pos">`,
#: which 3.11 rejects as "invalid keyword: 'pos'") that the element/attribute schema cannot see.
KEYWORDS_3_11 = {
    ("compiler", "angle"): {"radian"},
    ("compiler", "inertiafromgeom"): {"false"},
    ("geom", "type"): {"sphere", "box", "cylinder", "capsule", "mesh"},
    ("mesh", "content_type"): {"model/stl"},
    ("joint", "type"): {"free", "hinge"},
    ("site", "type"): {"sphere"},
    **{(s, "objtype"): {"site"} for s in ("framequat", "framezaxis", "framelinvel", "frameangvel", "framepos",
                                           "framelinacc")},
}
#: attributes whose values are names or paths, not keywords
NAME_ATTRS = {"name", "class", "childclass", "mesh", "material", "texture", "hfield", "site", "body", "joint",
              "objname", "refname", "body1", "body2", "geom1", "geom2", "target", "file", "meshdir", "texturedir",
              "assetdir", "model", "tendon", "actuator", "content_type"}
_NUMBER = re.compile(r"^[-+0-9.eE\s]*$")


# ----------------------------------------------------------------------------------------- checks
def check(d: Design, collision: str | None = None) -> None:
    """Refuse a bad option before building."""
    if collision is not None and collision not in COLLISION_CHOICES:
        raise ParameterError(f"--collision {collision!r} is not valid: one of {', '.join(COLLISION_CHOICES)}")


def schema_problems(root: ET.Element) -> list[str]:
    """Elements, attributes and keyword values of `root` that mujoco 3.11 or the installed mujoco refuse."""
    import mujoco

    problems = [f"3.11: {p}" for p in check_mjcf(root, parse_schema(SCHEMA_TEXT))]
    problems += [f"{mujoco.__version__}: {p}" for p in check_mjcf(root, parse_schema(mujoco.mj_printSchema(False, False)))]
    for el in root.iter():
        for attr, value in el.attrib.items():
            allowed = KEYWORDS_3_11.get((el.tag, attr))
            keyword = attr not in NAME_ATTRS and not _NUMBER.match(value)
            if (allowed is not None and value not in allowed) or (allowed is None and keyword):
                problems.append(f"<{el.tag} {attr}={value!r}>: not a keyword verified in mujoco 3.11")
    return problems


# ---------------------------------------------------------------------------------------- robot file
def _fmt(v) -> str:
    return " ".join(f"{float(x):.12g}" for x in v)


def _collides(g: ET.Element) -> bool:
    return g.get("class") != "visual" and not (g.get("contype") == "0" and g.get("conaffinity") == "0")


def _leg_body(bname: str, suffix: str) -> bool:
    return bname[:2] in LEGS and bname.endswith(suffix)


def _urdf_spheres(link: ET.Element | None) -> list[tuple[str, list[float], float]] | None:
    """(name, centre, radius) of every collision of a URDF link, or None unless all are spheres."""
    if link is None or from_urdf_link(link) is None:
        return None
    out = []
    for c in link.findall("collision"):
        o = c.find("origin")
        xyz = [float(v) for v in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()]
        out.append((c.get("name"), xyz, float(c.find("geometry/sphere").get("radius"))))
    return out


def _knee_spheres(urdf_root: ET.Element, d: Design, leg: str, body: str):
    """The sphere set a knee body gets in "spheres" mode, or None to keep the build's geoms."""
    found = _urdf_spheres(urdf_root.find(f"link[@name='{leg}_{body}']"))
    if found is not None:
        return [(n or f"{leg}_{body.lower()}_sphere_{k}", c, r) for k, (n, c, r) in enumerate(found)]
    if body == "KNEE_WHEEL":  # the URDF collides the wheel otherwise (hulls): rings on the tread
        s = tread_rings(d)
        return [(f"{leg}_{WHEEL_PART}_sphere_{k}", list(c), float(r))
                for k, (c, r) in enumerate(zip(s.for_leg(leg[0] == "L"), s.radii_m))]
    return None


def _classify(bname: str, gname: str) -> str:
    """Default class (contact group) of a collision geom."""
    if bname == "base":
        return "base"
    if gname.endswith("_drive"):
        return "drive"
    if _leg_body(bname, "_FOOT"):
        return "foot"
    if _leg_body(bname, "_SHANK") or _leg_body(bname, "_KNEE_WHEEL"):
        return "knee"
    return "thigh" if "_thigh_" in gname else "collision"


def _add_classes(root: ET.Element) -> None:
    """Contact-group classes under `collision`; every geom class massless (density 0)."""
    col = root.find(".//default[@class='collision']")
    if col is None:
        raise GeometryError("the build's MJCF has no default class 'collision'")
    col.find("geom").set("density", "0")
    for cls in ("base", "drive", "thigh", "knee"):
        ET.SubElement(ET.SubElement(col, "default", {"class": cls}), "geom")


def robot_root(build: BuildResult, d: Design, name: str, collision: str) -> tuple[ET.Element, dict]:
    """The mjlab robot file (meshes still named as in the build) and a summary of its collision."""
    root = ET.parse(build.out_dir / build.files.mjcf).getroot()
    urdf_root = ET.fromstring((build.out_dir / build.files.urdf).read_text())
    root.set("model", name)
    for tag in ("option", "size", "keyframe", "actuator"):
        for el in root.findall(tag):
            root.remove(el)
    _add_classes(root)
    kept_hulls = []
    for body in root.iter("body"):
        bname = body.get("name", "")
        knee_body = next((s for s in ("SHANK", "KNEE_WHEEL") if _leg_body(bname, f"_{s}")), None)
        spheres = None
        if collision == "spheres" and knee_body and d.knee:
            spheres = _knee_spheres(urdf_root, d, bname[:2], knee_body)
            if spheres is None:
                kept_hulls.append(bname)
        for g in body.findall("geom"):
            if not _collides(g):
                continue
            if spheres is not None:
                body.remove(g)
                continue
            gname = g.get("name", "")
            if bname == "base" and not gname.startswith("base_"):
                g.set("name", f"base_{gname}")
            cls = _classify(bname, gname)
            if cls != "foot":
                g.set("class", cls)
        for k, (gname, c, r) in enumerate(spheres or ()):
            body.insert(k, ET.Element("geom", {"name": gname, "class": "knee", "type": "sphere",
                                               "size": f"{r:.12g}", "pos": _fmt(c), "rgba": "0.2 0.6 0.9 0.4"}))
    used = {g.get("mesh") for g in root.iter("geom")}
    asset = root.find("asset")
    for mesh in list(asset.findall("mesh")) if asset is not None else []:
        if mesh.get("name") not in used:
            asset.remove(mesh)  # collision-only meshes go with their geoms
    sensor = root.find("sensor")
    if sensor is None:
        sensor = ET.SubElement(root, "sensor")
    ET.SubElement(sensor, "velocimeter", name="imu_lin_vel", site="imu")
    ET.SubElement(sensor, "gyro", name="imu_ang_vel", site="imu")
    ET.SubElement(sensor, "subtreeangmom", name="root_angmom", body="base")
    ET.SubElement(sensor, "subtreecom", name="subtree_com", body="base")
    for leg in LEGS:
        ET.SubElement(sensor, "framelinacc", name=f"{leg}_foot_linacc", objtype="site", objname=f"{leg}_foot")
    if not d.knee:
        knee_note = "the build's shank geoms (stock robot: no knee wheels)"
    elif collision == "spheres" and not kept_hulls:
        knee_note = "spheres (the training URDF's)"
    else:
        knee_note = "the build's MJCF geoms" + (f" on {', '.join(kept_hulls)}" if kept_hulls else "")
    summary = {"collision": collision, "knee_collision": knee_note}
    return root, summary


def geom_groups(root: ET.Element) -> dict[str, list[str]]:
    """Collision geom names by contact group (default class), in file order."""
    groups: dict[str, list[str]] = {k: [] for k in ("base", "drive", "thigh", "knee", "foot")}
    for g in root.iter("geom"):
        cls = g.get("class")
        if cls in groups:
            groups[cls].append(g.get("name"))
    return groups


def _xml(root: ET.Element) -> str:
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def check_robot_file(path: Path, mass_kg: float) -> dict:
    """Compile the robot file: the mass must equal the build's, with the file's compiler settings and also
    with `inertiafromgeom` left to MuJoCo's default ("auto", as when a scene attaches the robot)."""
    import mujoco
    import numpy as np

    masses = {}
    text = path.read_text()
    for label, xml in (("as written", text), ("inertiafromgeom auto", text.replace(' inertiafromgeom="false"', ""))):
        try:
            spec = mujoco.MjSpec.from_string(xml)
            spec.meshdir = str(path.parent / "assets")
            m = spec.compile()
        except ValueError as e:
            raise GeometryError(f"{path.name} does not compile ({label}): {str(e).splitlines()[0]}") from None
        masses[label] = float(np.sum(m.body_mass))
        if abs(masses[label] - mass_kg) > MASS_TOL_KG:
            raise GeometryError(f"{path.name} ({label}): total mass {masses[label]:.6f} kg differs from the "
                                f"build's {mass_kg:.6f} kg")
    if m.nu != 0 or m.nkey != 0 or int(np.sum(m.jnt_type == mujoco.mjtJoint.mjJNT_FREE)) != 1:
        raise GeometryError(f"{path.name}: expected no actuator, no keyframe and one free joint")
    return {"total_mass_kg": masses["as written"], "nq": int(m.nq), "nv": int(m.nv), "ngeom": int(m.ngeom)}


# ------------------------------------------------------------------------------- kneedesign's settle
def settle_crawl(robot_xml: Path, d: Design, pose: PoseRecord) -> dict:
    """kneedesign's own settle of the exported robot in `pose` on a flat floor.

    The robot file plus a floor plane and one position servo per joint (the design's kp / kv, +-80 N m, as
    the constants' default actuator) run through kneedesign's engine (`kneedesign.sim.engine.run_cases`,
    mujoco 4.x) for SETTLE_S at mjlab's 5 ms step; the final base height and contacts are what mjlab must
    reproduce (scripts/check_mjlab_roundtrip.sh).
    """
    import mujoco

    spec = mujoco.MjSpec.from_file(str(robot_xml))
    spec.option.timestep = SIM_DT_S
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05])
    for j in JOINT_NAMES:
        a = spec.add_actuator(name=j, target=j, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.set_to_position(kp=d.actuator_kp, kv=d.actuator_kv)
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcerange = [-EFFORT_LIMIT_NM, EFFORT_LIMIT_NM]
    posture = Posture.from_dict("crawl", dict(pose.q_rad), pose.base_height_m)
    res = run_cases(spec, [Case(name="settle", posture=posture, settle_s=0.0)], sample_hz=1.0 / (SIM_DT_S * DECIMATION),
                    duration_s=SETTLE_S, nthread=1, keep_trace=True)[0]
    if res.status != "ok":
        raise GeometryError(f"kneedesign's settle of the crawl pose failed: {res.reason}")
    tr = res.trace
    # a support is down when it touches in most of the last SETTLE_WINDOW samples: single samples chatter (at these
    # stiff gains the crawl vibrates by millimetres, and a loaded wheel's spheres touch and part; the shipped design
    # showed 2, 3 or 4 knees from sample to sample), as the round trip's mean force over its window does
    down = lambda flags: int((flags[-SETTLE_WINDOW:].mean(axis=0) > 0.5).sum())  # noqa: E731
    return {"base_height_m": float(tr.qpos[-1, 2]), "foot_contacts": down(tr.foot),
            "knee_contacts": down(tr.knee), "base_contact": bool(tr.base_contact[-1]),
            "giim_rad": float(tr.giim_rad[-1]), "duration_s": SETTLE_S, "timestep_s": SIM_DT_S}


# ---------------------------------------------------------------------------------- generated files
def _py(v) -> str:
    return repr(v)


def _joint_dict(q: Mapping[str, float]) -> str:
    return "{\n" + "".join(f'    "{j}": {q[j]!r},\n' for j in JOINT_NAMES) + "}"


def constants_text(name: str, d: Design, build: BuildResult, groups: dict, settled: dict | None,
                   summary: dict) -> str:
    stand, crawl = build.poses.stand, build.poses.crawl
    default_pose = "CRAWL" if crawl else "STAND"
    crawl_block = ("CRAWL_JOINT_POS = None  # the design has no crawl pose (stock robot or failed crawl check)\n"
                   "CRAWL_BASE_HEIGHT_M = None\nCRAWL_SETTLED = None\nCRAWL = None\n") if not crawl else f'''\
# crawl pose (design.json poses.crawl): base {crawl.base_height_m:.4f} m above flat ground on feet and knee wheels
CRAWL_JOINT_POS = {_joint_dict(crawl.q_rad)}
CRAWL_BASE_HEIGHT_M = {crawl.base_height_m!r}
# kneedesign's own settle of this file in the crawl pose (flat floor, POSITION_ACTUATOR gains, {SETTLE_S:g} s at
# {SIM_DT_S * 1000:g} ms): the base height mjlab should reproduce within 1 cm, and the contacts
CRAWL_SETTLED = {settled!r}
CRAWL = EntityCfg.InitialStateCfg(
    pos=(0.0, 0.0, CRAWL_BASE_HEIGHT_M + SPAWN_DROP_M),
    joint_pos=dict(CRAWL_JOINT_POS),
    joint_vel={{".*": 0.0}},
)
'''
    collision_names = (BASE_GEOM_REGEX, DRIVE_GEOM_REGEX, THIGH_GEOM_REGEX, KNEE_GEOM_REGEX, FOOT_GEOM_REGEX)
    return f'''"""mjlab constants for {name}: kneedesign {__version__}, design {d.hash[:8]} (preset {d.preset}).

Generated by `kneedesign export --target mjlab` (collision: {summary["collision"]}); edit freely. Imports mjlab,
never kneedesign. Typical use:

    from {name}.{name}_constants import get_robot_cfg, CRAWL
    cfg.scene.entities = {{"robot": get_robot_cfg(init_state=CRAWL)}}
"""

from pathlib import Path

import mujoco

from mjlab.actuator import BuiltinPositionActuatorCfg, DcMotorActuatorCfg
from mjlab.entity import EntityArticulationInfoCfg, EntityCfg
from mjlab.utils.spec_config import CollisionCfg

ROBOT_NAME = "{name}"
TASK_NAME = "{camel(name)}"
XML_PATH = Path(__file__).with_name("{name}.xml")
DESIGN_HASH = "{d.hash}"
PRESET = "{d.preset}"
KNEEDESIGN_VERSION = "{__version__}"
TOTAL_MASS_KG = {build.mass.total_kg!r}  # design.json mass.total_kg (= the robot file's)
BASE_BODY = "base"
IMU_SITE = "imu"
JOINT_NAMES = {tuple(JOINT_NAMES)!r}  # the file's joint order = the policy's action order
LEGS = {tuple(LEGS)!r}
FOOT_SITES = {tuple(f"{leg}_foot" for leg in LEGS)!r}
FOOT_LINACC_SENSORS = {tuple(f"{leg}_foot_linacc" for leg in LEGS)!r}
HAS_KNEE_WHEELS = {bool(d.knee)!r}

# Contact groups: default classes of the robot file, and regexes matching their geom names
# (anchored with $: mjlab's CollisionCfg matches by prefix, ContactMatch in full)
FOOT_BODY_REGEX = "{FOOT_BODY_REGEX}"
KNEE_BODY_REGEX = "{KNEE_BODY_REGEX}"  # knee wheels (none on the stock robot); bracket and shin are on <LEG>_SHANK
BASE_GEOM_REGEX = r"{BASE_GEOM_REGEX}"  # {len(groups["base"])} geoms on the base body
DRIVE_GEOM_REGEX = r"{DRIVE_GEOM_REGEX}"  # {len(groups["drive"])} drive housings (HFE on HIP, KFE on THIGH)
THIGH_GEOM_REGEX = r"{THIGH_GEOM_REGEX}"  # {len(groups["thigh"])} thigh geoms
KNEE_GEOM_REGEX = r"{KNEE_GEOM_REGEX}"  # {len(groups["knee"])} knee-part geoms ({summary["knee_collision"]})
FOOT_GEOM_REGEX = r"{FOOT_GEOM_REGEX}"  # {len(groups["foot"])} foot spheres
FOOT_GEOMS = {tuple(groups["foot"])!r}
DRIVE_GEOMS = {tuple(groups["drive"])!r}

# Actuators. Default: MuJoCo position servos at the design's gains, as kneedesign's MJCF (holds the crawl
# pose: feet and knees on the ground, no base contact). The DC-motor model (ANYdrive 80 N m, 7.5 rad/s) is
# an explicit PD in torch: at kp {d.actuator_kp:g} it is unstable at mjlab's 5 ms step, and at kp {DC_STIFFNESS:g} the
# crawl sags onto the base: it needs lower gains and a policy that holds the pose.
KP_NM_RAD = {float(d.actuator_kp)!r}
KV_NM_S_RAD = {float(d.actuator_kv)!r}
EFFORT_LIMIT_NM = {EFFORT_LIMIT_NM!r}
VELOCITY_LIMIT_RAD_S = {VELOCITY_LIMIT_RAD_S!r}
ACTION_SCALE = {ACTION_SCALE!r}  # joint target = default + ACTION_SCALE * action

POSITION_ACTUATOR = BuiltinPositionActuatorCfg(
    target_names_expr=(".*_HAA", ".*_HFE", ".*_KFE"),
    stiffness=KP_NM_RAD,
    damping=KV_NM_S_RAD,
    effort_limit=EFFORT_LIMIT_NM,
)


def dc_motor_actuator(stiffness: float = {DC_STIFFNESS!r}, damping: float = {DC_DAMPING!r}) -> DcMotorActuatorCfg:
    """ANYdrive as a DC motor (torque falls linearly to 0 at {VELOCITY_LIMIT_RAD_S:g} rad/s); needs lower gains."""
    return DcMotorActuatorCfg(
        target_names_expr=(".*_HAA", ".*_HFE", ".*_KFE"),
        stiffness=stiffness,
        damping=damping,
        effort_limit=EFFORT_LIMIT_NM,
        saturation_effort=EFFORT_LIMIT_NM,
        velocity_limit=VELOCITY_LIMIT_RAD_S,
    )


# Initial states: the design's poses, spawned SPAWN_DROP_M above their resting height
SPAWN_DROP_M = {SPAWN_DROP_M!r}
# stand pose (design.json poses.stand): base {stand.base_height_m:.4f} m above flat ground on the feet
STAND_JOINT_POS = {_joint_dict(stand.q_rad)}
STAND_BASE_HEIGHT_M = {stand.base_height_m!r}
STAND = EntityCfg.InitialStateCfg(
    pos=(0.0, 0.0, STAND_BASE_HEIGHT_M + SPAWN_DROP_M),
    joint_pos=dict(STAND_JOINT_POS),
    joint_vel={{".*": 0.0}},
)
{crawl_block}DEFAULT_INIT_STATE = {default_pose}  # the knee design starts in the crawl

# Collision: every robot collision geom collides with the terrain (contype 0 / conaffinity 1: never with
# each other, as legged_gym's ANYmal); priority 1 so the robot's (randomised) friction rules its contacts
COLLISION = CollisionCfg(
    geom_names_expr={collision_names!r},
    contype=0,
    conaffinity=1,
    condim=3,
    priority=1,
    friction=(0.8,),
)


def get_spec() -> mujoco.MjSpec:
    return mujoco.MjSpec.from_file(str(XML_PATH))


def get_robot_cfg(init_state: EntityCfg.InitialStateCfg | None = None, actuator=None) -> EntityCfg:
    """A fresh EntityCfg (default: crawl state and position servos)."""
    return EntityCfg(
        init_state=init_state or DEFAULT_INIT_STATE,
        collisions=(COLLISION,),
        spec_fn=get_spec,
        articulation=EntityArticulationInfoCfg(actuators=(actuator or POSITION_ACTUATOR,),
                                               soft_joint_pos_limit_factor=0.95),
        sort_actuators=True,
    )
'''


#: the actor's observation terms in order (mjlab's velocity task; no noise at evaluation)
OBSERVATIONS = MJLAB_OBSERVATIONS


def policy_spec_text(name: str, d: Design, poses: Poses) -> str:
    """policy_spec.toml: what `kneedesign simulate --policy run.onnx --policy-spec` needs to run the policy."""
    return spec_text(f"mjlab_{name}", f"policies trained on Kneedesign-Velocity-{{Flat,Slope}}-{camel(name)} "
                     "(mjlab 1.6)", d, poses, OBSERVATIONS, control_hz=1.0 / (SIM_DT_S * DECIMATION),
                     action_scale=ACTION_SCALE,
                     note="mjlab's actor terms in order: base_lin_vel, base_ang_vel, projected_gravity, joint_pos,\n"
                          "joint_vel, actions, command (scale 1, no clip; its training noise is off at evaluation).")


def init_text(name: str) -> str:
    return f'''"""{name} for mjlab: importing this package registers its velocity tasks (see tasks.py)."""

from . import {name}_constants as constants
from .tasks import register

TASK_IDS = register(constants)
'''


def launcher_text(name: str, script: str) -> str:
    """train.py / play.py: register the package's tasks, then run mjlab's `script` entry point."""
    Name = camel(name)
    usage = {
        "train": f"""    python train.py Kneedesign-Velocity-Slope-{Name} --env.scene.num-envs 4096
    python train.py Kneedesign-Velocity-Flat-{Name} --env.scene.num-envs 16 --agent.max-iterations 2 \\
        --agent.logger tensorboard --agent.upload-model False --gpu-ids None      # CPU smoke test""",
        "play": f"""    python play.py Kneedesign-Velocity-Slope-{Name} --checkpoint-file logs/rsl_rl/{name}_velocity/<run>/model_<it>.pt""",
    }[script]
    return f'''"""{script.capitalize()} {name} with mjlab: registers the tasks, then runs mjlab's {script} entry point.

{usage}

mjlab has no plugin entry point: its scripts only know tasks registered before they parse the command
line, so this file imports the package first. Generated by kneedesign {__version__}.
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import {name}  # noqa: E402,F401  (registers the tasks)

from mjlab.scripts.{script} import main  # noqa: E402

if __name__ == "__main__":
    main()
'''


def readme_text(name: str, d: Design, summary: dict, robot: dict, settled: dict | None) -> str:
    Name = camel(name)
    settle = (f"kneedesign's own settle of the crawl pose (its engine, this robot file, {SETTLE_S:g} s at 5 ms): base at "
              f"{settled['base_height_m']:.4f} m, {settled['foot_contacts']} feet and {settled['knee_contacts']} knee "
              f"wheels on the ground, base contact {settled['base_contact']}, GIIM {math.degrees(settled['giim_rad']):.1f} deg."
              if settled else "The design has no crawl pose: the tasks start from the stand pose.")
    return f"""# {name} for mjlab

Exported by kneedesign {__version__} from design `{d.hash[:8]}` (preset `{d.preset}`, shin tilt
{d.shin_tilt_deg:g} deg); total mass {robot["total_mass_kg"]:.6f} kg. Parameters and files: `export.json`.
The package imports mjlab (tested: mjlab 1.6.0, mujoco 3.11.0, mujoco-warp 3.11.0, rsl-rl-lib 5.4.2) and
never kneedesign: copy this folder into your training environment.

## Train, play, evaluate
    pip install mjlab==1.6.0                       # on a machine with an NVIDIA GPU
    python train.py Kneedesign-Velocity-Slope-{Name} --env.scene.num-envs 4096
    python train.py Kneedesign-Velocity-Flat-{Name} --env.scene.num-envs 16 --agent.max-iterations 2 \\
        --agent.logger tensorboard --agent.upload-model False --gpu-ids None     # CPU smoke test
    python play.py Kneedesign-Velocity-Slope-{Name} --checkpoint-file logs/rsl_rl/{name}_velocity/<run>/model_<it>.pt
    kneedesign simulate --preset {d.preset} --controller policy --policy logs/rsl_rl/{name}_velocity/<run>/<run>.onnx \\
        --policy-spec policy_spec.toml --slope 20 --command 0.3,0,0   # back in kneedesign (with this design's
        # options; needs onnxruntime): the paper's protocol is random commands in 0-0.75 on fixed slopes

The runner writes `<run>.onnx` beside each checkpoint: input `obs` [1, 48], output `actions` [1, 12], with the
observation normaliser baked in. `policy_spec.toml` says what the 48 values are (the actor's terms, in order)
and how actions become joint targets; kneedesign's closed-loop engine reads it. Closing the design loop
("which design crawls best"): export each candidate design, train each on a GPU with the same task and
budget, and compare their ONNX policies in kneedesign on the same slope cases (`kneedesign simulate`).

## Files
- `{name}/{name}.xml`, `{name}/assets/`: the robot only (no floor, options, keyframes or actuators:
  mjlab adds its own), `inertiafromgeom="false"` and massless geoms, so any compiler setting gives the
  design's mass. Parses in mujoco 3.11 and 4.x (checked against both schemas at export).
- `{name}/{name}_constants.py`: `get_spec()`, `get_robot_cfg()`, `POSITION_ACTUATOR` (kp {d.actuator_kp:g},
  kv {d.actuator_kv:g}, +-80 N m: the default), `dc_motor_actuator()` (ANYdrive 80 N m / 7.5 rad/s; needs lower
  gains, see its comment), `STAND`, `CRAWL`, `COLLISION`, `TOTAL_MASS_KG`, `DESIGN_HASH`, the contact-group regexes.
- `{name}/tasks.py`: `Kneedesign-Velocity-Flat-{Name}` and `Kneedesign-Velocity-Slope-{Name}`.
- `{name}/giim.py`: the paper's eq. 1-4 (GIIM, GIAM, the summed-angle reward) batched in torch.
- `train.py`, `play.py` (launchers that register the tasks first), `policy_spec.toml`.

## The task (the paper's training design, section II.B)
- Start: the crawl pose. {settle}
- Terrain (Slope): linear slopes, exponential slopes and craters with surface roughness, one column each,
  a 10-level curriculum up to 30 deg (robots that walk out of their patch move up). Flat: a plane.
- Domain randomisation: friction 0.3-1.25 on every robot geom (priority 1, so it rules the contact), base
  mass +-5 kg (a point mass at the base CoM), pushes, encoder bias and base CoM offset as mjlab's defaults.
- Commands: vx, vy in [-0.75, 0.75] m/s and yaw rate in [-0.75, 0.75] rad/s (the paper evaluates 0-0.75).
- Rewards: velocity tracking (linear and yaw); the eq. 4 GIIM reward (`giim.py`, weight 0.1: the sum
  of the faces' angle terms, 5-8 rad crawling at rest on feet and knees as measured in this task,
  -pi/2 without a support polygon; weight x value 0.66-0.74 vs 0.8 + 0.7-1.0 for tracking at rest); base
  contact (-1 per contact) and drive-housing contact (-0.5); knee and foot contacts are allowed; foot
  z-acceleration in the base frame (-1e-4 per (m/s^2)^2), torque rate (-1e-5 per (N m)^2), joint
  acceleration (-2.5e-7), action rate (-0.01) and joint limits (-1). Terminations: time out, base tilted
  over 70 deg, leaving the terrain.
- Observations (actor, as the paper's blind policy): base linear and angular velocity, projected gravity,
  joint positions minus the crawl pose, joint velocities, last action, command (48). The critic also sees
  the 187-ray height scan on the slope task.

## Collision (`--collision {summary["collision"]}`)
Knee parts: {summary["knee_collision"]}. Contact groups are default classes: `base` (geoms `base_*`),
`drive` (`<LEG>_HFE_drive`, `<LEG>_KFE_drive`), `thigh`, `knee` (bracket, shin, wheel; bodies `<LEG>_KNEE_WHEEL`),
`foot` (`<LEG>_foot` on bodies `<LEG>_FOOT`). Every robot geom collides with the terrain only.

## Known behaviour (measured with scripts/check_mjlab_roundtrip.sh, mujoco-warp 3.11 on the CPU)
- At the default servo gains (kp {d.actuator_kp:g}) and mjlab's 5 ms step the resting crawl vibrates by 2-5 mm.
- On heightfields (the slope task) a loaded foot or knee wheel drops to 0 N for single substeps now and then
  (flat planes: not seen), so instantaneous contact flags flicker; averaged over a policy step every support
  carries load. Contact-based terms that read the last substep only (air time) see this flicker.

## Checking the round trip
`scripts/check_mjlab_roundtrip.sh` in kneedesign's repository makes a venv with these pinned versions,
creates both tasks on the CPU, checks the crawl settle against kneedesign, runs one PPO iteration, exports
the ONNX and compares the observation vector with `policy_spec.toml` (about 10 min on 2 cores).
"""


# ------------------------------------------------------------------------------------------- write
def write(build: BuildResult, d: Design, dst: Path, name: str, collision: str | None = None) -> dict:
    collision = collision or "spheres"
    check(d, collision)
    src = build.out_dir / build.files.mjcf
    pkg = dst / name
    root, summary = robot_root(build, d, name, collision)
    copy_meshes(root, src.parent / ET.parse(src).getroot().find("compiler").get("meshdir", "."), pkg, d.hash[:8])
    root.find("compiler").set("inertiafromgeom", "false")
    problems = schema_problems(root)
    if problems:
        raise GeometryError(f"{name}.xml would not parse in every supported mujoco: {problems[0]}"
                            + (f" (+{len(problems) - 1} more)" if len(problems) > 1 else ""))
    groups = geom_groups(root)
    robot_file = pkg / f"{name}.xml"
    write_text(robot_file, _xml(root))
    robot = check_robot_file(robot_file, build.mass.total_kg)
    crawl = build.poses.crawl
    settled = settle_crawl(robot_file, d, crawl) if crawl else None
    write_text(pkg / f"{name}_constants.py", constants_text(name, d, build, groups, settled, summary))
    write_text(pkg / "__init__.py", init_text(name))
    for f in TEMPLATE_FILES:
        write_text(pkg / f, (TEMPLATE_DIR / f).read_text())
    for script in ("train", "play"):
        write_text(dst / f"{script}.py", launcher_text(name, script))
    write_text(dst / "policy_spec.toml", policy_spec_text(name, d, build.poses))
    write_text(dst / "README.md", readme_text(name, d, summary, robot, settled))
    return {**summary, "total_mass_kg": robot["total_mass_kg"],
            "task_ids": [t.format(Name=camel(name)) for t in TASK_IDS],
            "default_pose": "crawl" if crawl else "stand", "crawl_settled": settled,
            "contact_groups": {k: len(v) for k, v in groups.items()},
            "policy_spec": "policy_spec.toml", "observation_size": sum(o.size for o in OBSERVATIONS)}

"""URDF -> MJCF through the MuJoCo compiler and MjSpec edits.

Adds a free joint, 12 position actuators (kp/kv from the design), foot and knee sites, IMU-like and
Playground-style sensors, Menagerie-style visual/collision classes, `stand`/`crawl` keyframes, and a
`scene.xml` with floor and light. Visual geoms are massless and never collide; masses come only from
the URDF inertials (`inertiafromgeom="false"`), so MJCF mass equals URDF mass.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..params import Design
from .model import JOINT_NAMES, LEGS

#: Foot contact (priority, condim, friction), as the Menagerie ANYmal C foot class
FOOT_CONTACT = (1, 3, [0.8, 0.02, 0.01])
MUJOCO_EXT = ('<mujoco><compiler discardvisual="false" fusestatic="false" strippath="false" '
              'inertiafromgeom="false" balanceinertia="false" angle="radian" meshdir="{meshdir}"/></mujoco>')


def urdf_to_spec(urdf_text: str, meshdir: Path):
    """Compile our URDF into an MjSpec (meshes read from `meshdir`)."""
    import mujoco

    ext = MUJOCO_EXT.format(meshdir=str(meshdir))
    # the URDF's own <mujoco> block (for users who import the file directly) gives way to the build's
    text = re.sub(r"<mujoco>.*?</mujoco>", "", urdf_text, flags=re.S)
    text = re.sub(r"(<robot[^>]*>)", lambda m: m.group(1) + ext, text, count=1)
    return mujoco.MjSpec.from_string(text)


def build_mjcf(urdf_text: str, d: Design, meshdir_abs: Path, meshdir_rel: str, keyframes: dict,
               foot_sites: dict, knee_sites: dict, qpos0_height_m: float | None = None) -> tuple[str, float]:
    """MJCF text of the robot and its total mass [kg].

    keyframes: name -> (base_height_m, q dict); foot_sites / knee_sites: leg -> (body, pos in body).
    qpos0_height_m: base height of the model's default pose (every joint at 0, legs straight); the
    build gives the height at which the straight legs just touch a floor at z = 0, so `mj_resetData`
    starts above the ground, not in it. None: the stand keyframe's height (feet below the floor).
    """
    import mujoco

    meshdir = str(meshdir_abs)
    spec = urdf_to_spec(urdf_text, meshdir_abs)
    spec.modelname = d.robot_name
    spec.compiler.degree = False
    # implicit in the actuator damping: stiff position servos stay stable at the default 2 ms step
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # Menagerie-style classes
    main = spec.default
    vis = spec.add_default("visual", main)
    vis.geom.contype = 0
    vis.geom.conaffinity = 0
    vis.geom.group = 2
    vis.geom.density = 0
    col = spec.add_default("collision", main)
    col.geom.group = 3
    foot_cls = spec.add_default("foot", col)
    foot_cls.geom.priority, foot_cls.geom.condim, foot_cls.geom.friction = FOOT_CONTACT
    # assigning a class does not re-apply its defaults to geoms the URDF import made: set them too
    for g in spec.geoms:
        visual = g.contype == 0 and g.conaffinity == 0
        foot = not visual and g.type == mujoco.mjtGeom.mjGEOM_SPHERE and g.parent.name.endswith("_FOOT")
        g.classname = vis if visual else (foot_cls if foot else col)
        g.group = 2 if visual else 3
        if visual:
            g.density = 0
            g.mass = 0
            g.rgba = [0.85, 0.45, 0.1, 1] if g.type == mujoco.mjtGeom.mjGEOM_MESH else [0.3, 0.3, 0.33, 1]
        else:
            g.rgba = [0.2, 0.6, 0.9, 0.4]
            if foot:
                g.priority, g.condim, g.friction = FOOT_CONTACT
    base = spec.body("base")
    base.add_freejoint(name="root")
    # qpos0 keeps every joint angle at 0 (what legged_gym and Isaac Lab mean by it); the base is raised instead
    base.pos = [0, 0, keyframes["stand"][0] if qpos0_height_m is None else qpos0_height_m]
    base.add_site(name="imu", pos=[0, 0, 0], size=[0.01, 0, 0])
    for leg, (body, pos) in foot_sites.items():
        spec.body(body).add_site(name=f"{leg}_foot", pos=list(map(float, pos)), size=[0.01, 0, 0])
    for leg, (body, pos) in knee_sites.items():
        spec.body(body).add_site(name=f"{leg}_knee", pos=list(map(float, pos)), size=[0.01, 0, 0])
    for name in JOINT_NAMES:
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=d.actuator_kp, kv=d.actuator_kv)
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-80.0, 80.0]  # ANYmal C effort limit (robot_description/sources/anymal_c_lumped.yaml)
    S = mujoco.mjtSensor
    site = mujoco.mjtObj.mjOBJ_SITE
    for name, typ in (("imu_acc", S.mjSENS_ACCELEROMETER), ("imu_gyro", S.mjSENS_GYRO),
                      ("local_linvel", S.mjSENS_VELOCIMETER), ("imu_quat", S.mjSENS_FRAMEQUAT),
                      ("upvector", S.mjSENS_FRAMEZAXIS), ("global_linvel", S.mjSENS_FRAMELINVEL),
                      ("global_angvel", S.mjSENS_FRAMEANGVEL), ("position", S.mjSENS_FRAMEPOS)):
        spec.add_sensor(name=name, type=typ, objtype=site, objname="imu")
    # contacts the drives make with the base at the hip are structural, as in the Menagerie model
    for leg in LEGS:
        spec.add_exclude(bodyname1="base", bodyname2=f"{leg}_THIGH")
    model = spec.compile()
    for name, (h, q) in keyframes.items():
        qpos = np.zeros(model.nq)
        qpos[:7] = [0, 0, h, 1, 0, 0, 0]
        for j, v in q.items():
            qpos[model.jnt_qposadr[model.joint(j).id]] = v
        ctrl = np.array([q.get(n, 0.0) for n in JOINT_NAMES])
        spec.add_key(name=name, qpos=qpos.tolist(), ctrl=ctrl.tolist())
    model = spec.compile()
    xml = _full_precision(spec.to_xml(), model)
    # the compile needed the absolute folder; the file ships the relative one
    xml = xml.replace(f'meshdir="{meshdir}', 'meshdir="' + meshdir_rel).replace(str(meshdir), meshdir_rel)
    return xml, float(np.sum(model.body_mass))


def _fmt(v) -> str:
    return " ".join(f"{float(x):.12g}" for x in np.ravel(v))


def _full_precision(xml: str, model) -> str:
    """MjSpec.to_xml writes 6 significant digits; put back the compiled body poses and inertials.

    Keeps MJCF masses equal to the URDF's (52.13485 kg would otherwise become 52.13484 kg).
    """
    import xml.etree.ElementTree as ET

    import mujoco

    root = ET.fromstring(xml)
    for body in root.iter("body"):
        name = body.get("name")
        if name is None:
            continue
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
        if "pos" in body.attrib:
            body.set("pos", _fmt(model.body_pos[i]))
        if "quat" in body.attrib:
            body.set("quat", _fmt(model.body_quat[i]))
        inertial = body.find("inertial")
        if inertial is not None:
            inertial.attrib.pop("fullinertia", None)
            inertial.set("pos", _fmt(model.body_ipos[i]))
            inertial.set("quat", _fmt(model.body_iquat[i]))
            inertial.set("mass", f"{model.body_mass[i]:.12g}")
            inertial.set("diaginertia", _fmt(model.body_inertia[i]))
    for tag, obj in (("site", mujoco.mjtObj.mjOBJ_SITE), ("geom", mujoco.mjtObj.mjOBJ_GEOM)):
        for el in root.iter(tag):
            name = el.get("name")
            i = mujoco.mj_name2id(model, obj, name) if name else -1
            if i < 0 or (tag == "geom" and model.geom_type[i] == mujoco.mjtGeom.mjGEOM_MESH):
                continue  # compiled mesh geoms carry the mesh's own centring: keep the written pose
            arr = model.site_pos if tag == "site" else model.geom_pos
            qarr = model.site_quat if tag == "site" else model.geom_quat
            if "pos" in el.attrib:
                el.set("pos", _fmt(arr[i]))
            if "quat" in el.attrib:
                el.set("quat", _fmt(qarr[i]))
    for k, key in enumerate(root.iter("key")):
        key.set("qpos", _fmt(model.key_qpos[k]))
        key.set("ctrl", _fmt(model.key_ctrl[k]))
    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="unicode") + "\n"


def scene_xml(robot_file: str, name: str) -> str:
    """A scene with floor, light and sky that includes the robot file (same folder)."""
    return f"""<mujoco model="{name} scene">
  <include file="{robot_file}"/>
  <statistic center="0 0 0.25" extent="1.4"/>
  <visual>
    <headlight diffuse="0.6 0.6 0.6" ambient="0.3 0.3 0.3" specular="0 0 0"/>
    <global azimuth="140" elevation="-20" offwidth="1280" offheight="960"/>
  </visual>
  <asset>
    <texture type="skybox" builtin="gradient" rgb1="0.3 0.5 0.7" rgb2="0 0 0" width="512" height="3072"/>
    <texture type="2d" name="groundplane" builtin="checker" mark="edge" rgb1="0.2 0.3 0.4" rgb2="0.1 0.2 0.3"
      markrgb="0.8 0.8 0.8" width="300" height="300"/>
    <material name="groundplane" texture="groundplane" texuniform="true" texrepeat="5 5" reflectance="0.2"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" size="0 0 0.05" type="plane" material="groundplane" condim="3"/>
  </worldbody>
</mujoco>
"""

"""legged_gym / Isaac Gym export.

    DIR/resources/robots/<name>/urdf/<name>.urdf     relative mesh paths ../meshes/<part>.stl
    DIR/resources/robots/<name>/meshes/<part>.stl    metres
    DIR/<name>_config.py                             LeggedRobotCfg-style config (crawl pose, contacts)
    DIR/giim.py                                      the paper's eq. 4 GIIM reward (torch; see README)
    DIR/policy_spec.toml                             legged_gym's 48 observations, for kneedesign's engine
    DIR/README.md                                    where to copy what

Contact names (legged_gym matches rigid bodies by substring, after collapsing fixed joints that lack
`dont_collapse`): feet `FOOT`; knee wheels `KNEE_WHEEL`; penalised `base`, `HIP` (carries the HFE drive)
and `THIGH` (thigh and KFE drive). The paper (Fig. 3) penalises base and actuator contacts and tolerates
knee and foot contacts; the stock config's `SHANK` is left out because the modified shank (bracket and
shin) is part of the tolerated knee, and no knee-wheel name contains any penalised substring.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping

from .. import __version__
from ..build import BuildResult
from ..describe.model import JOINT_NAMES, LEGS
from ..fsutil import write_text
from ..params import Design
from ..results import PoseRecord
from .common import camel
from .giim_reward import readme_section, write_giim
from .policy_spec import LEGGED_GYM_OBSERVATIONS, spec_text
from .urdf import TrainingUrdf, copy_meshes, foot_mass_props, training_urdf

FOOT_NAME = "FOOT"
KNEE_NAME = "KNEE_WHEEL"
PENALIZE_CONTACTS_ON = ("base", "HIP", "THIGH")
TERMINATE_AFTER_CONTACTS_ON = ("base",)
#: legged_gym's ANYmal C PD gains [N m/rad, N m s/rad] (anymal_c_rough_config.py)
STIFFNESS = {"HAA": 80.0, "HFE": 80.0, "KFE": 80.0}
DAMPING = {"HAA": 2.0, "HFE": 2.0, "KFE": 2.0}
#: joint target = default + ACTION_SCALE * action (legged_gym's ANYmal C)
ACTION_SCALE = 0.5
#: spawn height above the pose's resting height, so the robot drops onto the ground [m]
SPAWN_DROP_M = 0.01


def robot_paths(name: str) -> tuple[str, str]:
    """(URDF path, mesh folder) relative to the export root (= legged_gym's LEGGED_GYM_ROOT_DIR)."""
    return f"resources/robots/{name}/urdf/{name}.urdf", f"resources/robots/{name}/meshes"


def write(build: BuildResult, d: Design, dst: Path, name: str) -> dict:
    urdf_rel, _ = robot_paths(name)
    src_urdf = build.out_dir / build.files.urdf
    tu = training_urdf(src_urdf.read_text(), d, name, foot_mass_props(build.mass))
    write_text(dst / urdf_rel, tu.text)
    copy_meshes(tu.mesh_files, src_urdf.parent, (dst / urdf_rel).parent)
    pose_name, pose = build.poses.training()
    write_text(dst / f"{name}_config.py", config_text(name, d, tu, pose_name, pose))
    write_giim(dst)
    joints = urdf_joint_order(tu.text)
    write_text(dst / "policy_spec.toml", spec_text(
        f"legged_gym_{name}", f"legged_gym policies for {name} (LeggedRobot observations)", d, build.poses,
        LEGGED_GYM_OBSERVATIONS, control_hz=50.0, action_scale=ACTION_SCALE, joint_order=joints, clip_actions=100.0,
        note="joint_order: the URDF's joint order; check it against gym.get_asset_dof_names() (Isaac Gym's DOF order)."))
    write_text(dst / "README.md", readme_text(name, d, tu, pose_name) + readme_section("legged_gym"))
    return {"knee_collision": tu.spheres.note if tu.spheres else None,
            "knee_collision_source": tu.spheres.source if tu.spheres else None, "default_pose": pose_name,
            "foot_name": FOOT_NAME, "knee_name": KNEE_NAME,
            "penalize_contacts_on": list(PENALIZE_CONTACTS_ON),
            "terminate_after_contacts_on": list(TERMINATE_AFTER_CONTACTS_ON)}


def urdf_joint_order(urdf_text: str) -> tuple[str, ...]:
    """The actuated joints in URDF file order."""
    import xml.etree.ElementTree as ET

    return tuple(j.get("name") for j in ET.fromstring(urdf_text).findall("joint") if j.get("name") in JOINT_NAMES)


def _angles(q: Mapping[str, float]) -> str:
    return "\n".join(f'            "{j}": {q[j]:.9f},' for j in JOINT_NAMES)


def config_text(name: str, d: Design, tu: TrainingUrdf, pose_name: str, pose: PoseRecord) -> str:
    cls = camel(name)
    urdf_rel, _ = robot_paths(name)
    h = pose.base_height_m
    knees = ", ".join(f"{leg}_{KNEE_NAME}" for leg in LEGS) if d.knee else None
    if knees:
        knee_comment = (f"# Knee contacts: the rigid bodies {knees} (fixed joints with dont_collapse=\"true\"),\n"
                        f"# each colliding as {tu.spheres.note}.\n"
                        f"# legged_gym has no knee field: find them with KNEE_NAME like foot_name, e.g.\n"
                        f"#   knee_names = [s for s in body_names if KNEE_NAME in s]")
    else:
        knee_comment = ("# Stock ANYmal C (no knee wheels): the knee contact is the top of the SHANK bodies,\n"
                        "# which this config does not penalise.")
    pose_comment = (f"{pose_name} pose of the build (design.json poses.{pose_name}): base {h:.4f} m above flat "
                    f"ground" + (", resting on feet and knee wheels" if pose_name == "crawl" else ""))
    return f'''"""legged_gym config for {name}: kneedesign {__version__}, design {d.hash[:8]} (preset {d.preset}).

Generated by `kneedesign export --target legged_gym`; edit freely. Copy this file to
legged_gym/envs/{name}/{name}_config.py and register the task in legged_gym/envs/__init__.py:

    from legged_gym.envs.anymal_c.anymal import Anymal
    from .{name}.{name}_config import {cls}Cfg, {cls}CfgPPO
    task_registry.register("{name}", Anymal, {cls}Cfg(), {cls}CfgPPO())

(`Anymal` runs the ANYdrive actuator network below; with `LeggedRobot` set use_actuator_network = False.)
"""

from legged_gym.envs.base.legged_robot_config import LeggedRobotCfg, LeggedRobotCfgPPO

{knee_comment}
KNEE_NAME = "{KNEE_NAME}"


class {cls}Cfg(LeggedRobotCfg):
    class init_state(LeggedRobotCfg.init_state):
        # {pose_comment};
        # spawned {SPAWN_DROP_M:g} m higher so the robot settles onto the ground
        pos = [0.0, 0.0, {h + SPAWN_DROP_M:.4f}]  # x, y, z [m]
        default_joint_angles = {{  # target angles [rad] when action = 0.0
{_angles(pose.q_rad)}
        }}

    class control(LeggedRobotCfg.control):
        # legged_gym's ANYmal C PD gains (the actuator network replaces them when enabled); kneedesign's
        # MJCF holds the crawl pose with kp {d.actuator_kp:g}, and kp 80 sags in it
        stiffness = {STIFFNESS!r}  # [N*m/rad]
        damping = {DAMPING!r}  # [N*m*s/rad]
        action_scale = {ACTION_SCALE!r}
        decimation = 4
        use_actuator_network = True
        actuator_net_file = "{{LEGGED_GYM_ROOT_DIR}}/resources/actuator_nets/anydrive_v3_lstm.pt"

    class asset(LeggedRobotCfg.asset):
        file = "{{LEGGED_GYM_ROOT_DIR}}/{urdf_rel}"
        name = "{name}"
        foot_name = "{FOOT_NAME}"
        # substring match on rigid-body names: base, HIP (HFE drive) and THIGH (thigh + KFE drive) are the
        # base and actuator contacts the paper penalises (Fig. 3); knee wheels and shank (bracket, shin)
        # are tolerated, and no knee-wheel name contains HIP or THIGH.
        penalize_contacts_on = {list(PENALIZE_CONTACTS_ON)!r}
        # The {pose_name} pose leaves {pose.base_drive_clearance_m:.3f} m under the base and drives: soft PD gains sag
        # and touch it (early terminations). Remove "base" here to only penalise base contacts.
        terminate_after_contacts_on = {list(TERMINATE_AFTER_CONTACTS_ON)!r}
        collapse_fixed_joints = True  # feet and knee wheels survive: their joints carry dont_collapse="true"
        self_collisions = 1  # 1 = off, as legged_gym's ANYmal
        # our STL meshes are z-up already
        flip_visual_attachments = False
        # capsules would lengthen the drive cylinders by their radius at both ends, into the knee wheel
        replace_cylinder_with_capsule = False

    class rewards(LeggedRobotCfg.rewards):
        base_height_target = {h:.4f}
        max_contact_force = 500.0


class {cls}CfgPPO(LeggedRobotCfgPPO):
    class runner(LeggedRobotCfgPPO.runner):
        run_name = ""
        experiment_name = "{name}"
'''


def readme_text(name: str, d: Design, tu: TrainingUrdf, pose_name: str) -> str:
    urdf_rel, mesh_rel = robot_paths(name)
    foot_line = (f"the foot module ({d.foot_mass_kg * 1000:g} g) sits on `<LEG>_FOOT` as in ANYbotics' URDF."
                 if d.knee else "`<LEG>_FOOT` carries the stock foot (250 g) as in ANYbotics' URDF.")
    knee = (f"- Knee wheels: links `<LEG>_{KNEE_NAME}` on fixed joints with `dont_collapse=\"true\"`, colliding as "
            f"{tu.spheres.note}.\n") if d.knee else "- Stock ANYmal C: no knee wheels.\n"
    return f"""# {name} for legged_gym (Isaac Gym)

Exported by kneedesign {__version__} from design `{d.hash[:8]}` (preset `{d.preset}`, shin tilt
{d.shin_tilt_deg:g} deg). Parameters and files: `export.json`.

## Copy
1. `resources/robots/{name}/` -> `<legged_gym>/resources/robots/{name}/` (URDF + meshes; mesh paths are
   relative, `../meshes/<part>.stl`).
2. `{name}_config.py` -> `<legged_gym>/legged_gym/envs/{name}/{name}_config.py` (add an empty `__init__.py`).
3. Register the task in `<legged_gym>/legged_gym/envs/__init__.py` as the config's docstring shows, then
   `python legged_gym/scripts/train.py --task={name}`.

## What the files assume
- `asset.file = "{{LEGGED_GYM_ROOT_DIR}}/{urdf_rel}"`, meshes in `{mesh_rel}/`.
- Feet: links `<LEG>_FOOT` (`foot_name = "{FOOT_NAME}"`), spheres r = {d.foot_radius_m * 1000:.0f} mm.
{knee}- Penalised contacts (substring match): {", ".join(f"`{s}`" for s in PENALIZE_CONTACTS_ON)} = base and drives (HFE
  drive on `<LEG>_HIP`, KFE drive on `<LEG>_THIGH`); termination on `base`.
- Default joint angles: the design's {pose_name} pose.
- Masses: {foot_line}
"""

"""Policy specs of the training exports: the observation/action layout a trained ONNX policy expects.

`kneedesign simulate --policy run.onnx --policy-spec policy_spec.toml` (the closed-loop engine's policy
hook) reads it. Format (TOML), as the engine issue lists it:

    control_hz = 50                        # policy rate [Hz]
    history_length = 1                     # observation frames stacked (1: none)
    action_scale = 0.5                     # joint target = action_offset + action_scale * action
    action_offset = "default_joint_pos"    # the [default_joint_pos] table below
    joint_order = ["LF_HAA", ...]          # order of the actions and of the joint observations
    last_action_feedback = true            # the previous action is an observation
    [default_joint_pos]                    # the export's default pose [rad], by joint
    [[observation]]                        # in order: name, scale (number or list), clip (0 = none);
    name = "base_lin_vel"                  # each term is value * scale, then clipped to +-clip
    scale = 1.0
    clip = 0.0

Observation names (kneedesign's engine `Observation` fields in brackets): base_lin_vel (3, base frame,
[base_lin_vel_b_m_s]), base_ang_vel (3, [base_ang_vel_b_rad_s]), projected_gravity (3,
[projected_gravity_b]), joint_pos_rel (12, joint_pos_rad - default), joint_vel (12, [joint_vel_rad_s]),
last_action (12, the previous raw output), command (3: vx, vy, yaw rate, [command]).
:func:`policy_observation` builds the vector from a MuJoCo state from first principles; the round-trip
check compares it with what mjlab computes for the same state.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple, Sequence

import numpy as np

from .. import __version__
from ..describe.model import JOINT_NAMES
from ..errors import ParameterError
from ..params import Design


class Term(NamedTuple):
    """One observation term: name, number of values, scale (number or per-value list), clip (None: none)."""

    name: str
    size: int
    scale: float | tuple[float, ...]
    clip: float | None


DOC = {
    "base_lin_vel": "base origin linear velocity, base frame [m/s]",
    "base_ang_vel": "base angular velocity, base frame [rad/s]",
    "projected_gravity": "unit gravity direction in the base frame ((0, 0, -1) level)",
    "joint_pos_rel": "joint angles minus action_offset, joint_order [rad]",
    "joint_vel": "joint rates, joint_order [rad/s]",
    "last_action": "the policy's previous raw output (before scale and offset)",
    "command": "velocity command vx [m/s], vy [m/s], yaw rate [rad/s], base frame",
}

#: mjlab 1.6's velocity task actor (mjlab.tasks.velocity.velocity_env_cfg): scale 1, no clip
MJLAB_OBSERVATIONS = (
    Term("base_lin_vel", 3, 1.0, None), Term("base_ang_vel", 3, 1.0, None), Term("projected_gravity", 3, 1.0, None),
    Term("joint_pos_rel", 12, 1.0, None), Term("joint_vel", 12, 1.0, None), Term("last_action", 12, 1.0, None),
    Term("command", 3, 1.0, None),
)
#: legged_gym's LeggedRobot.compute_observations (obs_scales lin_vel 2, ang_vel 0.25, dof_pos 1, dof_vel 0.05;
#: commands_scale (2, 2, 0.25); clip_observations 100)
LEGGED_GYM_OBSERVATIONS = (
    Term("base_lin_vel", 3, 2.0, 100.0), Term("base_ang_vel", 3, 0.25, 100.0), Term("projected_gravity", 3, 1.0, 100.0),
    Term("command", 3, (2.0, 2.0, 0.25), 100.0), Term("joint_pos_rel", 12, 1.0, 100.0),
    Term("joint_vel", 12, 0.05, 100.0), Term("last_action", 12, 1.0, 100.0),
)
#: Isaac Lab's velocity task policy group (isaaclab_tasks locomotion velocity_env_cfg, flat: no height scan):
#: base_lin_vel, base_ang_vel, projected_gravity, velocity_commands, joint_pos_rel, joint_vel_rel, last_action
ISAACLAB_OBSERVATIONS = (
    Term("base_lin_vel", 3, 1.0, None), Term("base_ang_vel", 3, 1.0, None), Term("projected_gravity", 3, 1.0, None),
    Term("command", 3, 1.0, None), Term("joint_pos_rel", 12, 1.0, None), Term("joint_vel", 12, 1.0, None),
    Term("last_action", 12, 1.0, None),
)


def _toml(v) -> str:
    return "[" + ", ".join(repr(float(x)) for x in v) + "]" if isinstance(v, (tuple, list)) else repr(float(v))


def spec_text(what: str, d: Design, design_json: dict, terms: Sequence[Term], control_hz: float,
              action_scale: float) -> str:
    """policy_spec.toml for `what`, with the design's crawl pose (stand without one) as default_joint_pos."""
    poses = design_json["poses"]
    pose_name = "crawl" if poses.get("crawl") else "stand"
    q = poses[pose_name]["q_rad"]
    lines = [
        f"# Observation/action spec of {what}.",
        f"# kneedesign {__version__}, design {d.hash[:8]}. The ONNX input 'obs' [1, {sum(t.size for t in terms)}] is the",
        "# [[observation]] terms concatenated in order (each: value * scale, then clipped to +-clip if clip > 0);",
        "# the output 'actions' [1, 12] maps to joint targets = action_offset + action_scale * action, joint_order.",
        f"control_hz = {control_hz:g}",
        "history_length = 1",
        f"action_scale = {action_scale!r}",
        'action_offset = "default_joint_pos"',
        "joint_order = [" + ", ".join(f'"{j}"' for j in JOINT_NAMES) + "]",
        "last_action_feedback = true",
        "",
        f"# default_joint_pos: the {pose_name} pose (design.json poses.{pose_name}), joint_order [rad]",
        "[default_joint_pos]",
        *(f"{j} = {q[j]!r}" for j in JOINT_NAMES),
    ]
    for t in terms:
        lines += ["", f"# {t.size} values: {DOC[t.name]}", "[[observation]]", f'name = "{t.name}"',
                  f"scale = {_toml(t.scale)}", f"clip = {0.0 if t.clip is None else t.clip!r}"]
    return "\n".join(lines) + "\n"


def read_policy_spec(path: Path) -> dict:
    """policy_spec.toml as a dict."""
    import tomllib

    return tomllib.loads(Path(path).read_text())


def rotation_wxyz(q) -> np.ndarray:
    """3x3 rotation of a quaternion w, x, y, z (normalised here)."""
    w, x, y, z = np.asarray(q, float) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def policy_observation(spec: dict, qpos, qvel, last_action, command) -> np.ndarray:
    """The observation vector `spec` describes, from one robot state (a reference builder).

    ``qpos`` (7 + J) and ``qvel`` (6 + J) in MuJoCo's free-joint convention (world position, quaternion
    w x y z world <- base, world linear velocity of the base origin, angular velocity in the base frame),
    joints in ``spec["joint_order"]``; ``last_action`` (J,) the previous raw policy output; ``command`` (3,)
    vx, vy, yaw rate in the base frame.
    """
    qpos, qvel = np.asarray(qpos, float), np.asarray(qvel, float)
    rot = rotation_wxyz(qpos[3:7])
    default = np.array([spec["default_joint_pos"][j] for j in spec["joint_order"]])
    terms = {
        "base_lin_vel": rot.T @ qvel[0:3],
        "base_ang_vel": qvel[3:6],
        "projected_gravity": rot.T @ np.array([0.0, 0.0, -1.0]),
        "joint_pos_rel": qpos[7:] - default,
        "joint_vel": qvel[6:],
        "last_action": np.asarray(last_action, float),
        "command": np.asarray(command, float),
    }
    out = []
    for ob in spec["observation"]:
        if ob["name"] not in terms:
            raise ParameterError(f"policy spec observation {ob['name']!r}: not one of {', '.join(terms)}")
        v = terms[ob["name"]] * np.asarray(ob["scale"], float)
        if ob["clip"] > 0:
            v = np.clip(v, -ob["clip"], ob["clip"])
        out.append(v)
    return np.concatenate(out)

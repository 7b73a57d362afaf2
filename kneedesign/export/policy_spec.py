"""Policy specs of the training exports: the observation/action layout a trained ONNX policy expects.

`kneedesign simulate --controller policy --policy run.onnx --policy-spec policy_spec.toml` reads it: the
format is the closed-loop engine's (`kneedesign.sim.policy`, issue 14), written here key for key:

    name = "..."
    control_hz = 50.0                      # policy rate [Hz]
    history = 1                            # observation frames stacked
    action_scale = 0.5                     # joint target = default_joint_pos_rad + action_scale * action
    last_action_feedback = true            # the "actions" term is the previous raw action
    clip_observations = 100.0              # default clip of every term
    clip_actions = 100.0
    joint_order = ["LF_HAA", ...]          # order of the actions and of dof_pos / dof_vel
    [default_joint_pos_rad]                # the export's default pose [rad], by joint
    [[observation]]                        # in order: term, scale (number or one per component), clip
    term = "base_lin_vel"
    scale = 1.0

Terms (the engine's `Observation` fields in brackets): base_lin_vel (3, base frame [base_lin_vel_b_m_s]),
base_ang_vel (3 [base_ang_vel_b_rad_s]), projected_gravity (3 [projected_gravity_b]), commands (3: vx,
vy, yaw rate [command]), dof_pos (J, joint angle minus default), dof_vel (J), actions (J, the last raw
actions). :func:`policy_observation` builds the vector from a MuJoCo state from first principles; the
round-trip check compares it with what mjlab computes for the same state.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple, Sequence

import numpy as np

from .. import __version__
from ..describe.model import JOINT_NAMES
from ..errors import ParameterError
from ..params import Design

if TYPE_CHECKING:
    from ..results import Poses


class Term(NamedTuple):
    """One observation term: engine term name, number of values, scale (number or per-value list), clip (None:
    the framework clips nothing)."""

    term: str
    size: int
    scale: float | tuple[float, ...]
    clip: float | None


DOC = {
    "base_lin_vel": "base origin linear velocity, base frame [m/s]",
    "base_ang_vel": "base angular velocity, base frame [rad/s]",
    "projected_gravity": "unit gravity direction in the base frame ((0, 0, -1) level)",
    "dof_pos": "joint angles minus default_joint_pos_rad, joint_order [rad]",
    "dof_vel": "joint rates, joint_order [rad/s]",
    "actions": "the policy's previous raw output (before scale and offset)",
    "commands": "velocity command vx [m/s], vy [m/s], yaw rate [rad/s], base frame",
}
#: mjlab's own term names for the same quantities (its observation manager's actor terms)
MJLAB_TERM_NAMES = {"base_lin_vel": "base_lin_vel", "base_ang_vel": "base_ang_vel",
                    "projected_gravity": "projected_gravity", "joint_pos": "dof_pos", "joint_vel": "dof_vel",
                    "actions": "actions", "command": "commands"}
#: "no clip" for frameworks that clip nothing (the engine's valid range ends at 1e9)
NO_CLIP = 1.0e6

#: mjlab 1.6's velocity task actor (mjlab.tasks.velocity.velocity_env_cfg): scale 1, no clip
MJLAB_OBSERVATIONS = (
    Term("base_lin_vel", 3, 1.0, None), Term("base_ang_vel", 3, 1.0, None), Term("projected_gravity", 3, 1.0, None),
    Term("dof_pos", 12, 1.0, None), Term("dof_vel", 12, 1.0, None), Term("actions", 12, 1.0, None),
    Term("commands", 3, 1.0, None),
)
#: legged_gym's LeggedRobot.compute_observations (obs_scales lin_vel 2, ang_vel 0.25, dof_pos 1, dof_vel 0.05;
#: commands_scale (2, 2, 0.25); clip_observations 100)
LEGGED_GYM_OBSERVATIONS = (
    Term("base_lin_vel", 3, 2.0, 100.0), Term("base_ang_vel", 3, 0.25, 100.0), Term("projected_gravity", 3, 1.0, 100.0),
    Term("commands", 3, (2.0, 2.0, 0.25), 100.0), Term("dof_pos", 12, 1.0, 100.0),
    Term("dof_vel", 12, 0.05, 100.0), Term("actions", 12, 1.0, 100.0),
)
#: Isaac Lab's velocity task policy group (isaaclab_tasks locomotion velocity_env_cfg, flat: no height scan):
#: base_lin_vel, base_ang_vel, projected_gravity, velocity_commands, joint_pos_rel, joint_vel_rel, last_action
ISAACLAB_OBSERVATIONS = (
    Term("base_lin_vel", 3, 1.0, None), Term("base_ang_vel", 3, 1.0, None), Term("projected_gravity", 3, 1.0, None),
    Term("commands", 3, 1.0, None), Term("dof_pos", 12, 1.0, None), Term("dof_vel", 12, 1.0, None),
    Term("actions", 12, 1.0, None),
)


def _toml(v) -> str:
    return "[" + ", ".join(repr(float(x)) for x in v) + "]" if isinstance(v, (tuple, list)) else repr(float(v))


def spec_text(name: str, what: str, d: Design, poses: Poses, terms: Sequence[Term], control_hz: float,
              action_scale: float, joint_order: Sequence[str] = JOINT_NAMES, clip_actions: float | None = None,
              note: str = "") -> str:
    """policy_spec.toml (the engine's format) with the design's crawl pose (stand without one) as default."""
    pose_name, pose = poses.training()
    q = pose.q_rad
    clips = {t.clip for t in terms}
    clip_obs = NO_CLIP if clips == {None} else max(c for c in clips if c is not None)
    lines = [
        f"# Observation/action spec of {what}.",
        f"# kneedesign {__version__}, design {d.hash[:8]}. The ONNX input [1, {sum(t.size for t in terms)}] is the",
        "# [[observation]] terms concatenated in order (value * scale, clipped at +-clip); the output [1, 12]",
        "# gives joint targets = default_joint_pos_rad + action_scale * action, in joint_order.",
        *([f"# {line}" for line in note.splitlines()] if note else []),
        f'name = "{name}"',
        f"control_hz = {float(control_hz)!r}",
        "history = 1",
        f"action_scale = {float(action_scale)!r}",
        "last_action_feedback = true",
        f"clip_observations = {float(clip_obs)!r}" + ("  # the framework clips nothing" if clips == {None} else ""),
        f"clip_actions = {float(clip_actions if clip_actions is not None else NO_CLIP)!r}",
        "joint_order = [" + ", ".join(f'"{j}"' for j in joint_order) + "]",
        "",
        f"[default_joint_pos_rad]  # the {pose_name} pose (design.json poses.{pose_name})",
        *(f"{j} = {q[j]!r}" for j in joint_order),
    ]
    for t in terms:
        lines += ["", "[[observation]]", f'term = "{t.term}"  # {t.size} values: {DOC[t.term]}',
                  f"scale = {_toml(t.scale)}"]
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
    """The observation vector `spec` (a parsed policy_spec.toml) describes, from one robot state.

    A reference builder from first principles: ``qpos`` (7 + J) and ``qvel`` (6 + J) in MuJoCo's free-joint
    convention (world position, quaternion w x y z world <- base, world linear velocity of the base
    origin, angular velocity in the base frame), joints in the robot file's order (``JOINT_NAMES``);
    ``last_action`` (J,) the previous raw output in ``spec["joint_order"]``; ``command`` (3,) vx, vy, yaw
    rate in the base frame.
    """
    qpos, qvel = np.asarray(qpos, float), np.asarray(qvel, float)
    rot = rotation_wxyz(qpos[3:7])
    perm = [JOINT_NAMES.index(j) for j in spec["joint_order"]]
    default = np.array([spec["default_joint_pos_rad"].get(j, 0.0) for j in spec["joint_order"]])
    terms = {
        "base_lin_vel": rot.T @ qvel[0:3],
        "base_ang_vel": qvel[3:6],
        "projected_gravity": rot.T @ np.array([0.0, 0.0, -1.0]),
        "dof_pos": qpos[7:][perm] - default,
        "dof_vel": qvel[6:][perm],
        "actions": np.asarray(last_action, float) if spec.get("last_action_feedback", True) else
        np.zeros(len(perm)),
        "commands": np.asarray(command, float),
    }
    out = []
    for ob in spec["observation"]:
        if ob["term"] not in terms:
            raise ParameterError(f"policy spec observation {ob['term']!r}: not one of {', '.join(terms)}")
        clip = float(ob.get("clip", spec.get("clip_observations", 100.0)))
        out.append(np.clip(terms[ob["term"]] * np.asarray(ob.get("scale", 1.0), float), -clip, clip))
    return np.concatenate(out)

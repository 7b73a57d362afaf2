"""Trained policies (ONNX) as controllers: ``--policy FILE.onnx --policy-spec SPEC`` (issue 14, section 4).

A policy spec (TOML or JSON) says how the engine's :class:`~kneedesign.sim.control.Observation`
becomes the policy's input vector and its output becomes joint targets:

- ``observation``: the terms, in order, each ``{term, scale, clip}`` (scale a number or one per
  component; clip defaults to ``clip_observations``). Terms (:data:`OBS_TERMS`): ``base_lin_vel``
  and ``base_ang_vel`` (base frame), ``projected_gravity``, ``commands`` (vx, vy, yaw rate),
  ``dof_pos`` (joint angle minus its default), ``dof_vel``, ``actions`` (the last raw actions; zeros
  when ``last_action_feedback`` is false), ``foot_contact`` and ``knee_contact`` (0/1, LF RF LH RH);
- ``history``: how many observation frames are stacked (oldest first; at reset the first frame is
  repeated);
- ``action_scale`` and ``default_joint_pos_rad`` (the offset): targets = default + scale * action,
  after clipping the action at ``clip_actions``;
- ``joint_order``: the policy's joint order for ``dof_*`` and actions (mapped by name onto the MJCF's);
- ``control_hz``.

``SPEC`` is a file path or the name of a shipped spec (:func:`shipped_specs`):
``legged_gym_anymal_c_flat`` (legged_gym's 48 observations). The ONNX model takes one float32
input (B, history x observation size) and returns (B, J) actions; onnxruntime runs it on the CPU,
batched over the cases, on one thread (the rollout threads keep the cores).
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from kneedesign.errors import InputFileError, ParameterError
from kneedesign.sim.control import Observation, register_controller

SPEC_DIR = Path(__file__).with_name("policies")
OBS_TERMS = ("base_lin_vel", "base_ang_vel", "projected_gravity", "commands", "dof_pos", "dof_vel", "actions",
             "foot_contact", "knee_contact")
_SPEC_KEYS = ("name", "control_hz", "history", "action_scale", "last_action_feedback", "clip_observations",
              "clip_actions", "joint_order", "default_joint_pos_rad", "observation")


@dataclass(frozen=True)
class ObsTerm:
    term: str
    scale: tuple[float, ...]  # one value, or one per component
    clip: float


@dataclass(frozen=True)
class PolicySpec:
    """A validated policy spec (see the module docstring). Angles in rad."""

    name: str
    control_hz: float
    history: int
    action_scale: float
    last_action_feedback: bool
    clip_observations: float
    clip_actions: float
    joint_order: tuple[str, ...]
    default_joint_pos_rad: tuple[float, ...]  # in joint_order
    observation: tuple[ObsTerm, ...]

    def term_size(self, term: str) -> int:
        return {"base_lin_vel": 3, "base_ang_vel": 3, "projected_gravity": 3, "commands": 3,
                "foot_contact": 4, "knee_contact": 4}.get(term, len(self.joint_order))

    @property
    def obs_size(self) -> int:
        """Size of one observation frame."""
        return sum(self.term_size(t.term) for t in self.observation)


def shipped_specs() -> tuple[str, ...]:
    return tuple(sorted(p.stem for p in SPEC_DIR.glob("*.toml")))


def load_policy_spec(spec: str | Path) -> PolicySpec:
    """A spec from a .toml / .json file or a shipped spec's name; InputFileError naming file and key."""
    path = Path(spec)
    if not path.suffix and not path.exists():
        path = SPEC_DIR / f"{spec}.toml"
        if not path.is_file():
            raise InputFileError(f"--policy-spec {spec}: no such file, and not a shipped spec "
                                 f"(one of {', '.join(shipped_specs())})")
    try:
        text = path.read_text()
    except OSError as e:
        raise InputFileError(f"{path}: cannot read the policy spec ({e.strerror or e})") from None
    try:
        raw = json.loads(text) if path.suffix == ".json" else tomllib.loads(text)
    except (ValueError, tomllib.TOMLDecodeError) as e:
        raise InputFileError(f"{path}: {e}") from None
    return _parse(raw, path)


def _parse(raw: dict, path: Path) -> PolicySpec:
    def fail(key: str, msg: str) -> InputFileError:
        return InputFileError(f"{path}: {key}: {msg}")

    unknown = sorted(set(raw) - set(_SPEC_KEYS))
    if unknown:
        raise fail(unknown[0], f"unknown key (valid: {', '.join(_SPEC_KEYS)})")

    def number(key, default, lo, hi, integer=False):
        v = raw.get(key, default)
        if v is None:
            raise fail(key, "missing")
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or not (lo <= v <= hi):
            raise fail(key, f"{v!r} is out of range: valid [{lo:g}, {hi:g}]")
        if integer and int(v) != v:
            raise fail(key, f"{v!r} is not an integer")
        return int(v) if integer else float(v)

    joints = raw.get("joint_order")
    if not isinstance(joints, list) or not joints or not all(isinstance(j, str) for j in joints) \
            or len(set(joints)) != len(joints):
        raise fail("joint_order", "need a list of distinct joint names")
    defaults = raw.get("default_joint_pos_rad", {})
    if not isinstance(defaults, dict):
        raise fail("default_joint_pos_rad", "need a table joint = angle [rad]")
    extra = sorted(set(defaults) - set(joints))
    if extra:
        raise fail("default_joint_pos_rad", f"{extra[0]!r} is not in joint_order")
    clip_obs = number("clip_observations", 100.0, 0.0, 1e9)
    terms = []
    obs = raw.get("observation")
    if not isinstance(obs, list) or not obs:
        raise fail("observation", "need a list of {term, scale, clip} tables")
    for i, t in enumerate(obs):
        where = f"observation[{i}]"
        if not isinstance(t, dict) or t.get("term") not in OBS_TERMS:
            raise fail(where, f"term {t.get('term') if isinstance(t, dict) else t!r} is not valid: one of "
                              f"{', '.join(OBS_TERMS)}")
        bad = sorted(set(t) - {"term", "scale", "clip"})
        if bad:
            raise fail(where, f"unknown key {bad[0]!r} (valid: term, scale, clip)")
        scale = t.get("scale", 1.0)
        scale = tuple(float(s) for s in (scale if isinstance(scale, list) else [scale]))
        terms.append(ObsTerm(term=t["term"], scale=scale, clip=float(t.get("clip", clip_obs))))
    spec = PolicySpec(
        name=str(raw.get("name", path.stem)), control_hz=number("control_hz", None, 0.1, 1000.0),
        history=number("history", 1, 1, 100, integer=True), action_scale=number("action_scale", None, 0.0, 100.0),
        last_action_feedback=bool(raw.get("last_action_feedback", True)), clip_observations=clip_obs,
        clip_actions=number("clip_actions", 100.0, 0.0, 1e9), joint_order=tuple(joints),
        default_joint_pos_rad=tuple(float(defaults.get(j, 0.0)) for j in joints), observation=tuple(terms))
    for i, t in enumerate(spec.observation):
        if len(t.scale) not in (1, spec.term_size(t.term)):
            raise fail(f"observation[{i}]", f"scale has {len(t.scale)} values; {t.term} has {spec.term_size(t.term)}")
    return spec


def observation_vector(spec: PolicySpec, obs: Observation, perm: np.ndarray, last_action: np.ndarray) -> np.ndarray:
    """(B, obs_size) one observation frame: the spec's terms, scaled and clipped (float64).

    Args:
        perm: (J,) index into ``obs.joint_names`` of each of the spec's joints.
        last_action: (B, J) the last raw actions, spec joint order.
    """
    default = np.asarray(spec.default_joint_pos_rad)
    parts = []
    for t in spec.observation:
        if t.term == "base_lin_vel":
            v = obs.base_lin_vel_b_m_s
        elif t.term == "base_ang_vel":
            v = obs.base_ang_vel_b_rad_s
        elif t.term == "projected_gravity":
            v = obs.projected_gravity_b
        elif t.term == "commands":
            v = obs.command
        elif t.term == "dof_pos":
            v = obs.joint_pos_rad[:, perm] - default
        elif t.term == "dof_vel":
            v = obs.joint_vel_rad_s[:, perm]
        elif t.term == "actions":
            v = last_action if spec.last_action_feedback else np.zeros_like(last_action)
        elif t.term == "foot_contact":
            v = obs.foot_contact.astype(float)
        else:
            v = obs.knee_contact.astype(float)
        parts.append(np.clip(v * np.asarray(t.scale), -t.clip, t.clip))
    return np.concatenate(parts, axis=1)


class PolicyController:
    """An ONNX policy run by onnxruntime on the CPU for the whole batch (see the module docstring).

    Args:
        policy: path of the .onnx file.
        spec: a :class:`PolicySpec`, a spec file path or a shipped spec's name.
    """

    def __init__(self, policy: str | Path, spec: PolicySpec | str | Path):
        self.spec = spec if isinstance(spec, PolicySpec) else load_policy_spec(spec)
        self.control_hz = self.spec.control_hz
        path = Path(policy)
        if not path.is_file():
            raise InputFileError(f"--policy {path}: file not found")
        try:
            import onnxruntime as ort
        except ImportError:
            raise ParameterError("--policy needs onnxruntime: pip install 'kneedesign[policy]'") from None
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        opts.inter_op_num_threads = 1
        try:
            self._session = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as e:  # noqa: BLE001 - onnxruntime raises its own exception types
            raise InputFileError(f"{path}: not a loadable ONNX model ({str(e).splitlines()[0]})") from None
        inputs, outputs = self._session.get_inputs(), self._session.get_outputs()
        if len(inputs) != 1 or not outputs:
            raise InputFileError(f"{path}: the policy needs one input and an output (has {len(inputs)} inputs)")
        self._input = inputs[0].name
        width = inputs[0].shape[-1] if inputs[0].shape else None
        want = self.spec.obs_size * self.spec.history
        if isinstance(width, int) and width != want:
            raise InputFileError(f"{path}: input width {width}, but spec {self.spec.name} makes "
                                 f"{self.spec.obs_size} x {self.spec.history} = {want} observations")
        self._perm = np.zeros(0, int)
        self._history = np.zeros((0, 0))
        self._last = np.zeros((0, 0))

    def __deepcopy__(self, memo) -> "PolicyController":
        """A copy for another lane of the engine: the same (thread-safe) onnxruntime session, its own state."""
        other = object.__new__(PolicyController)
        other.__dict__.update(self.__dict__)
        other._perm, other._history, other._last = self._perm.copy(), self._history.copy(), self._last.copy()
        return other

    def reset(self, obs: Observation, cases: Sequence) -> None:
        names = list(obs.joint_names)
        missing = [j for j in self.spec.joint_order if j not in names]
        if missing:
            raise ParameterError(f"policy spec {self.spec.name}: joints {missing} are not actuated in the model")
        if len(self.spec.joint_order) != len(names):
            raise ParameterError(f"policy spec {self.spec.name} drives {len(self.spec.joint_order)} joints; the "
                                 f"model has {len(names)}")
        self._perm = np.array([names.index(j) for j in self.spec.joint_order], int)
        b = obs.batch_size
        self._last = np.zeros((b, len(self._perm)))
        frame = observation_vector(self.spec, obs, self._perm, self._last)
        self._history = np.tile(frame, (1, self.spec.history))

    def actions(self, obs: Observation) -> np.ndarray:
        """(B, J) raw actions (spec joint order) for ``obs``; updates the history and last action."""
        frame = observation_vector(self.spec, obs, self._perm, self._last)
        n = self.spec.obs_size
        self._history = np.concatenate([self._history[:, n:], frame], axis=1)
        out = self._session.run(None, {self._input: self._history.astype(np.float32)})[0]
        out = np.asarray(out, float).reshape(obs.batch_size, -1)
        if out.shape[1] != len(self._perm):
            raise ParameterError(f"policy output has {out.shape[1]} actions; spec {self.spec.name} has "
                                 f"{len(self._perm)} joints")
        self._last = np.clip(out, -self.spec.clip_actions, self.spec.clip_actions)
        return self._last

    def __call__(self, obs: Observation) -> np.ndarray:
        act = self.actions(obs)
        targets_spec = np.asarray(self.spec.default_joint_pos_rad) + self.spec.action_scale * act
        targets = np.empty_like(targets_spec)
        targets[:, self._perm] = targets_spec
        return targets


register_controller("policy", PolicyController)

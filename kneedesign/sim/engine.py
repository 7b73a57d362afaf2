"""Scenario engine: run cases (slope, heading, friction, mass, posture, push, tilt ramp) of one MJCF.

Public API (what a study sweeper calls)::

    results = run_cases(model, cases, sample_hz=100.0, duration_s=4.0, nthread=2, keep_trace=False,
                        controller=None)

- ``model``: path to an MJCF file (str/Path), an ``mujoco.MjSpec`` or a compiled ``mujoco.MjModel``.
  The floor must be a world plane geom; the robot has one free joint.
- ``cases``: list of :class:`Case` (frozen). Returns one :class:`CaseResult` per case, same order;
  ``CaseResult.metrics()`` gives the issue's metric names as a JSON-ready dict.
- Results do not depend on batching: a case run alone and inside a batch give identical metrics.
- A case that diverges (non-finite state, MuJoCo's automatic reset, runaway velocity) comes back
  with ``status="diverged"`` and a reason; a bad case (e.g. unknown joint) with ``status="error"``.

Method. One compiled model serves every case: held postures run as one ``mujoco.batch.Batch`` of
that model with each case's gravity, friction, servo gains and base mass as per-simulation fields
(``mj_setConst`` where the mass changes), stepped open-loop on ``nthread`` threads, recording every
state; tilt ramps, pushes and closed loops give each case its own model copy (identical sizes) for
``mujoco.rollout``. Both record the same states bit for bit; the batch saves the 3.4 MB copy per case.
Slopes rotate gravity instead of the floor, so the floor stays the plane z = 0 and "height above
the slope" is world z.
A slope of angle ``slope_rad`` rises towards the uphill direction, which is at ``-heading_rad``
from the robot's forward axis (+x): heading 0 faces uphill, +pi/2 puts uphill on the robot's right
(the robot is yawed +90 deg from uphill), pi faces downhill. The tilt table ramps the slope from
0 with per-body forces m_i (g(t) - g(0)) applied at the body CoMs (exactly a change of gravity),
and the push is a world force on the base; both enter rollout as ``xfrc_applied`` controls.
With a ``controller`` (:mod:`kneedesign.sim.control`), the batch is stepped one control period at a
time and the controller sets the joint targets in between (:mod:`kneedesign.sim.closedloop`); the
posture-hold controller reproduces the open-loop results bit for bit.

The robot-floor contacts come from MuJoCo contact sensors that :func:`load_model` adds
(:func:`kneedesign.sim.contacts.add_contact_sensors`): rollout records them at every step from the
simulation's own constraint solve, and the scorer reads the rows at ``sample_hz`` (vectorised over
all samples, no second ``mj_forward``). Chosen by measurement (``benchmarks/sim_throughput.py``):
re-running ``mj_forward`` on restored states and copying the contact arrays cost ~30 % of the
rollout at 50 Hz; one contact sensor over the robot's subtree (the 32 most loaded contacts, world
positions and normal forces), one for the net force, the CoM and its velocity, and a "touching"
sensor per base and drive housing add 4-6 % to the rollout, and scoring the rows ~4 %. Traces
(``keep_trace``) add a touching sensor per foot and knee wheel. The GIA is

.. math:: a_{gi} = g - a_{com} = -(F_{contact} + F_{push}) / m_{total},

which holds because gravity, the push and the ground are the only external forces; a test checks
it against the finite-differenced CoM velocity. Margins come from :mod:`kneedesign.stability`.

Metrics: the registry's (:mod:`kneedesign.metrics`; ``CaseResult.metrics()``), over the samples
with t >= ``Case.settle_s``: the static margins (``cog_height_m`` mean CoM height above the floor,
``giim_*``, ``giam_min``, ``reward_mean``, ``base_contact``, ``tumbled`` (base z axis more than 60 deg
from the floor normal at any recorded step), ``com_drift_m`` (largest in-plane CoM displacement from its
position at ``settle_s``: it includes a lean under a compliant hold)) and the gait metrics of
:mod:`kneedesign.sim.gait` (command tracking, uphill progress, GIIM over 1 s windows and at contact
switches, contact fractions, ``slip_m``: the sliding of the feet and wheels alone, cost of transport,
torque saturation, knee force); the per-limb ones need a traced model (per-foot and per-knee
sensors). Tilt-table cases are scored up
to their failure, and a divergence after the failure does not void it (it goes into ``reason``).
By default (``no_creep``) every case model uses elliptic friction cones with impratio 100:
MuJoCo's default soft pyramidal friction lets loaded contacts creep, which reads as sliding.
"""

from __future__ import annotations

import copy
import math
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import NamedTuple, Sequence

import mujoco
import mujoco.rollout
import numpy as np

from kneedesign.errors import InputFileError, ParameterError
from kneedesign.metrics import BY_NAME, VALUE_METRICS
from kneedesign.names import LEGS
from kneedesign.sim.commands import CommandDraw, check_command, command_schedule
from kneedesign.sim.closedloop import (ClosedLoopRecord, Lanes, RobotIO, SharedModel, joint_torques, quat_to_mat,
                                       record_spec, robot_io, run_closed_loop, set_case_fields, without_history)
from kneedesign.sim.contacts import (MAX_SENSED_CONTACTS, MAX_SENSED_TERRAIN_CONTACTS, SENSOR_PREFIX, SensorLayout,
                                     add_contact_sensors, classify_geoms,
                                     ground_contacts_from_sensors, limb_contacts_from_sensors, sensor_layout)
from kneedesign.sim.control import Controller
from kneedesign.sim.gait import gait_values
from kneedesign.sim.ground import FieldGround, PlaneGround, install, model_ground, recorded
from kneedesign.stability import margins_batch
from kneedesign.tolerances import TIME_EDGE_S, ZERO_NORM

G_M_S2 = 9.81
TUMBLE_TILT_RAD = math.radians(60.0)
"""Base tilt (angle of its z axis from the floor normal, i.e. roll or pitch) that counts as tumbled."""
GIIM_HOLD_S = 0.2
"""GIIM must stay negative this long to count as tumbling on the tilt table."""
SLIP_FAIL_M = 0.05
"""CoM displacement along the slope that counts as sliding."""
SLIP_ONSET_SPEED_M_S = 0.01
"""The slide onset angle is the slope at the last sample whose in-plane CoM speed was below this."""
MAX_SPEED = 500.0
"""Any |qvel| component above this [m/s or rad/s] marks a diverged rollout."""
NO_CREEP_IMPRATIO = 100.0
"""Friction-to-normal impedance ratio used with elliptic cones when ``no_creep`` is on."""
MAX_BATCH_CASES = 32
"""Cases per rollout call (their recorded states and sensor rows are held in memory together)."""
MAX_BATCH_BYTES = 512 * 2**20
"""...and fewer when their records would take more than this (long tilt-table ramps)."""
INITIAL_DROP_M = 0.002
"""Postured robots start this far above their resting height and settle onto the ground."""


# ----------------------------------------------------------------------------------- dataclasses
@dataclass(frozen=True)
class Posture:
    """Joint targets held by the position actuators and the resting base height (level base).

    Attributes:
        name: e.g. "stand", "crawl", "crouch".
        q_rad: ((joint name, angle [rad]), ...) for the actuated joints.
        base_height_m: base origin height above flat ground at rest [m].
    """

    name: str
    q_rad: tuple[tuple[str, float], ...]
    base_height_m: float

    @classmethod
    def from_dict(cls, name: str, q: dict[str, float], base_height_m: float) -> "Posture":
        return cls(name=name, q_rad=tuple(sorted((k, float(v)) for k, v in q.items())), base_height_m=float(base_height_m))


@dataclass(frozen=True)
class Push:
    """A constant world-frame force on the base over a time window."""

    force_n: tuple[float, float, float]
    start_s: float
    duration_s: float


@dataclass(frozen=True)
class Case:
    """One scenario. All fields SI; see the module docstring for the slope/heading convention.

    Attributes:
        name: label carried into the result.
        slope_rad: constant slope in [0, pi/2); with ``tilt_rate_rad_s`` > 0, the ramp's end angle.
        heading_rad: robot yaw relative to the uphill direction.
        friction: sliding friction coefficient mu set on every geom (contact mu = max of the pair).
        base_mass_delta_kg: added to the free body's mass (inertia scaled in proportion).
        posture: joint targets and base height; None keeps the model's qpos0 and zero controls.
        joint_noise_rad: ((joint, offset [rad]), ...) added to the initial joint angles.
        push: optional force impulse on the base.
        tilt_rate_rad_s: > 0 makes a tilt-table case: slope 0 until ``settle_s``, then rising at this
            rate up to ``slope_rad``.
        settle_s: samples before this time are not scored (the robot settles) [s].
        hold_kp_nm_rad: position gain set on every position-servo actuator (bias = -kp q, damping
            kept); None keeps the model's gains.
        seed: provenance of randomised fields, and the seed of drawn commands.
        command: (vx [m/s], vy [m/s], yaw rate [rad/s]) velocity command in the base frame, for
            closed-loop controllers (a held posture ignores it).
        command_draw: draw the command instead (:class:`kneedesign.sim.commands.CommandDraw`, seeded
            by ``seed``); None keeps ``command``.
    """

    name: str = "case"
    slope_rad: float = 0.0
    heading_rad: float = 0.0
    friction: float = 0.8
    base_mass_delta_kg: float = 0.0
    posture: Posture | None = None
    joint_noise_rad: tuple[tuple[str, float], ...] = ()
    push: Push | None = None
    tilt_rate_rad_s: float = 0.0
    settle_s: float = 0.3
    hold_kp_nm_rad: float | None = None
    seed: int | None = None
    command: tuple[float, float, float] = (0.0, 0.0, 0.0)
    command_draw: CommandDraw | None = None

    def __post_init__(self):
        checks = [
            ("slope_rad", self.slope_rad, 0.0 <= self.slope_rad < math.pi / 2, "[0, pi/2)"),
            ("heading_rad", self.heading_rad, math.isfinite(self.heading_rad), "finite"),
            ("friction", self.friction, 0.0 < self.friction <= 10.0, "(0, 10]"),
            ("base_mass_delta_kg", self.base_mass_delta_kg, -20.0 < self.base_mass_delta_kg < 100.0, "(-20, 100)"),
            ("tilt_rate_rad_s", self.tilt_rate_rad_s, 0.0 <= self.tilt_rate_rad_s <= 1.0, "[0, 1]"),
            ("settle_s", self.settle_s, self.settle_s >= 0.0, ">= 0"),
            ("hold_kp_nm_rad", self.hold_kp_nm_rad, self.hold_kp_nm_rad is None or 0.0 < self.hold_kp_nm_rad <= 1e5,
             "None or (0, 1e5]"),
        ]
        for name, value, ok, rng in checks:
            if not ok:
                raise ParameterError(f"Case.{name}={value}: valid range {rng}")
        object.__setattr__(self, "command", check_command(self.command))

    def as_dict(self) -> dict:
        """JSON-ready description (SI; the posture as its name, joint angles and base height)."""
        out = {k: getattr(self, k) for k in ("name", "slope_rad", "heading_rad", "friction", "base_mass_delta_kg",
                                              "tilt_rate_rad_s", "settle_s", "hold_kp_nm_rad", "seed")}
        out["posture"] = None if self.posture is None else {
            "name": self.posture.name, "q_rad": dict(self.posture.q_rad), "base_height_m": self.posture.base_height_m}
        out["joint_noise_rad"] = dict(self.joint_noise_rad)
        out["command"] = list(self.command)
        out["command_draw"] = None if self.command_draw is None else {
            "speed_range_m_s": list(self.command_draw.speed_range_m_s),
            "yaw_range_rad_s": list(self.command_draw.yaw_range_rad_s), "resample_s": self.command_draw.resample_s}
        out["push"] = None if self.push is None else {
            "force_n": list(self.push.force_n), "start_s": self.push.start_s, "duration_s": self.push.duration_s}
        return out

    def command_at(self, t_s: np.ndarray) -> np.ndarray:
        """(K, 3) velocity command at times ``t_s`` (base frame: vx, vy [m/s], yaw rate [rad/s])."""
        return command_schedule(self.command, self.command_draw, self.seed, t_s)

    def slope_at(self, t_s: np.ndarray) -> np.ndarray:
        """Slope angle [rad] at times ``t_s``."""
        t_s = np.asarray(t_s, float)
        if self.tilt_rate_rad_s <= 0.0:
            return np.full(t_s.shape, self.slope_rad)
        return np.clip((t_s - self.settle_s) * self.tilt_rate_rad_s, 0.0, self.slope_rad)


def gravity_vector(slope_rad: float | np.ndarray, heading_rad: float) -> np.ndarray:
    """World gravity [m/s^2] for a floor tilted by ``slope_rad`` with uphill at -heading from +x.

    Returns shape (3,) for a scalar slope or (k, 3) for an array.
    """
    slope = np.asarray(slope_rad, float)
    uphill = np.array([math.cos(heading_rad), -math.sin(heading_rad), 0.0])
    g = G_M_S2 * (-np.sin(slope)[..., None] * uphill - np.cos(slope)[..., None] * np.array([0.0, 0.0, 1.0]))
    return g


@dataclass(frozen=True)
class Trace:
    """Sampled time series of one case (arrays over K samples; scored samples have t >= settle_s)."""

    t_s: np.ndarray
    slope_rad: np.ndarray
    giim_rad: np.ndarray
    giam_m_s2: np.ndarray
    reward_rad: np.ndarray
    cog_height_m: np.ndarray
    com_drift_m: np.ndarray  # in-plane CoM displacement from settle_s (the com_drift_m metric's series)
    tilt_rad: np.ndarray
    foot: np.ndarray  # (K, 4) bool, LF RF LH RH
    knee: np.ndarray  # (K, 4) bool
    base_contact: np.ndarray  # (K,) bool
    other_contact: np.ndarray  # (K,) bool, another robot geom (shank, thigh...) touches
    gia_m_s2: np.ndarray  # (K, 3)
    com_m: np.ndarray  # (K, 3)
    com_vel_m_s: np.ndarray  # (K, 3) whole-body CoM velocity
    contacts_m: np.ndarray  # (K, N, 3), NaN-padded loaded contact points
    qpos: np.ndarray  # (K, nq) sampled generalized positions (for rendering)
    base_pos_m: np.ndarray | None = None  # (K, 3) base origin, world
    base_quat_wxyz: np.ndarray | None = None  # (K, 4) base orientation, world <- base
    base_lin_vel_m_s: np.ndarray | None = None  # (K, 3) base origin velocity, world
    joint_names: tuple[str, ...] = ()  # the J actuated joints, MJCF order
    joint_pos_rad: np.ndarray | None = None  # (K, J)
    joint_vel_rad_s: np.ndarray | None = None  # (K, J)
    joint_target_rad: np.ndarray | None = None  # (K, J) position targets acting at the sample
    joint_torque_nm: np.ndarray | None = None  # (K, J) actuator torques (None for non-servo actuators)
    command: np.ndarray | None = None  # (K, 3) velocity command (vx, vy, yaw rate), base frame
    knee_force_n: np.ndarray | None = None  # (K, 4) knee wheel normal ground force [N]
    foot_force_w_n: np.ndarray | None = None  # (K, 4, 3) ground force on each foot, world frame [N]
    knee_force_w_n: np.ndarray | None = None  # (K, 4, 3) ground force on each knee wheel, world frame [N]


@dataclass(frozen=True)
class CaseResult:
    """Metrics of one case: ``values`` maps the registry's metric names (:mod:`kneedesign.metrics`)
    to their values; each is also an attribute (``result.giim_min_rad``; NaN, or False for a bool,
    when the case has no value for it). :meth:`metrics` gives the JSON-ready dict."""

    case: Case
    status: str  # "ok" | "diverged" | "error"
    reason: str = ""
    values: dict = field(default_factory=dict)
    failure_mode: str | None = None  # tilt table: "tumble" | "slide" | None (survived the ramp)
    failure_slope_rad: float | None = None
    trace: Trace | None = field(default=None, compare=False, repr=False)

    def __getattr__(self, name: str):
        m = BY_NAME.get(name)
        if m is None or m.kind == "text":
            raise AttributeError(name)
        v = self.__dict__.get("values", {}).get(name)
        if v is None:
            return False if m.kind == "bool" else math.nan
        return v

    def metrics(self) -> dict:
        """JSON-ready metrics: name, status, reason, every registry metric (None when the case has no
        finite value for it), angles flagged ``deg_alias`` also in degrees under *_deg keys."""
        out = {"name": self.case.name, "status": self.status, "reason": self.reason}
        for m in VALUE_METRICS:
            out[m.name] = getattr(self, m.name)
        for m in VALUE_METRICS:
            if m.deg_key:
                out[m.deg_key] = math.degrees(getattr(self, m.name))
        if self.case.tilt_rate_rad_s > 0.0:
            out["failure_mode"] = self.failure_mode
            out["failure_slope_deg"] = None if self.failure_slope_rad is None else math.degrees(self.failure_slope_rad)
        return {k: _json_value(v) for k, v in out.items()}


def _json_value(v):
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    return v


# ------------------------------------------------------------------------------------ model prep
def load_model(model, trace: bool = True, terrain=None, terrain_seed: int = 0,
               slope_frame: bool = False, sample_hz: float | None = None,
               every_step: frozenset[str] = frozenset()) -> mujoco.MjModel:
    """Compile ``model`` (MJCF path or MjSpec) with the engine's contact sensors, on ``terrain``.

    The sensors (:func:`kneedesign.sim.contacts.add_contact_sensors`) are passive: the physics is that
    of the file (textures are dropped; render from the file). ``trace=False`` leaves out the per-foot
    and per-knee sensors that only traces and controllers need (sweeps). ``terrain`` (a
    :mod:`kneedesign.sim.terrain` terrain, default the plane) replaces the floor plane by its
    heightfield, seeded with ``terrain_seed``, its constant incline left to gravity with
    ``slope_frame`` (:mod:`kneedesign.sim.ground`); the compiled model records it. A compiled MjModel
    is accepted when it came from here (it has the sensors) and, if ``terrain`` is given, was
    compiled on that terrain.

    ``sample_hz``: the engine's sensors are computed only on the steps that open-loop scoring reads
    (every ``1 / (sample_hz timestep)`` steps from t = 0, :func:`_sample_sensors`) instead of every
    step; the rows read are the same bit for bit, and such a model serves :func:`run_cases` at that
    ``sample_hz``, with a controller only if ``every_step`` names the sensors it observes
    (:func:`observed_sensors`), which are then computed at every step. None computes them all every step.
    """
    if isinstance(model, mujoco.MjModel):
        if sensor_layout(model) is None:
            raise InputFileError("run_cases needs the MJCF path or MjSpec (it adds its contact sensors), or a model "
                                 "compiled by kneedesign.sim.engine.load_model; got an MjModel without them")
        have = recorded(model)
        want = None if terrain is None or not terrain.hfield else (terrain, int(terrain_seed), bool(slope_frame))
        if terrain is not None and have != want:
            raise InputFileError(f"the compiled model is on terrain {have[0].name if have else 'plane'!r}, not "
                                 f"{terrain.name!r}: compile it with load_model(..., terrain=...)")
        return model
    if isinstance(model, mujoco.MjSpec):
        spec = model.copy()
        where = "MjSpec"
    else:
        path = Path(model)
        if not path.is_file():
            raise InputFileError(f"{path}: MJCF file not found")
        where = str(path)
        try:
            spec = mujoco.MjSpec.from_file(str(path))
        except ValueError as exc:
            raise InputFileError(f"{path}: {str(exc).splitlines()[0]}") from exc
    try:
        on_field = terrain is not None and terrain.hfield
        if on_field:
            install(spec, terrain, terrain_seed, slope_frame)
        add_contact_sensors(spec, n_slots=MAX_SENSED_TERRAIN_CONTACTS if on_field else MAX_SENSED_CONTACTS,
                            trace=trace)
        if sample_hz is not None:
            _sample_sensors(spec, sample_hz, every_step)
        _drop_textures(spec)
        return spec.compile()
    except ValueError as exc:
        raise InputFileError(f"{where}: {str(exc).splitlines()[0]}") from exc


def _sample_stride(sample_hz: float, dt: float) -> int:
    """Steps between two samples at ``sample_hz`` (rounded to whole steps, at least 1)."""
    return max(1, int(round(1.0 / (sample_hz * dt))))


def observed_sensors(fields) -> frozenset[str] | None:
    """The engine's sensors (names without :data:`SENSOR_PREFIX`) that a closed loop's observation reads
    for the Observation ``fields`` (a controller's ``observes``; None: every field, so every sensor):
    the feet's or the knees' contact sensors for their contact flags and forces, nothing else (the
    rest of the observation is the state)."""
    if fields is None:
        return None
    out = set()
    for kind in ("foot", "knee"):
        if {f"{kind}_contact", f"{kind}_force_n"} & set(fields):
            out |= {f"{kind}_{leg}" for leg in LEGS}
    return frozenset(out)


def _sample_sensors(spec: mujoco.MjSpec, sample_hz: float, every_step: frozenset[str] = frozenset()) -> None:
    """Let MuJoCo compute the engine's sensors (:data:`SENSOR_PREFIX`) only on the sampled steps.

    Scoring reads the sensor rows j = stride, 2 stride, ... (time j dt). A sensor with ``interval =
    [period, phase]`` and a one-sample history is computed at the first forward pass whose time
    reaches ``phase + n period`` (n = 1, 2, ...), and reads its last value back otherwise. With
    period = stride dt and phase = -dt / 2 that is exactly the step of each sampled row, with half a
    step of margin against the rounding of the accumulated time. The other rows hold stale values and
    are never read; the file's own sensors are left as they are. Measured: the engine's sensors cost
    10-20 % of a held step computed every step (benchmarks/sweep_throughput.py prints it), 11 % of a
    trotting one and 17 % of a crawling one (paper design, replayed controls, CPU time). The sensors
    named in ``every_step`` (a closed loop's observed ones) stay computed at every step.
    """
    if not (0.0 < sample_hz <= 10_000.0):
        raise ParameterError(f"sample_hz={sample_hz}: valid range (0, 10000]")
    dt = float(spec.option.timestep)
    stride = _sample_stride(sample_hz, dt)
    if stride == 1:
        return
    keep = {SENSOR_PREFIX + name for name in every_step}
    for s in spec.sensors:
        if s.name.startswith(SENSOR_PREFIX) and s.name not in keep:
            s.nsample = 1
            s.interval = [stride * dt, -0.5 * dt]


def sensor_period_s(model: mujoco.MjModel, name: str = "contacts") -> float:
    """Period at which ``model`` computes the engine's sensor ``name`` (without the prefix; default the
    robot-floor contacts) [s]; 0 when it computes it every step (or has no such sensor)."""
    i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, SENSOR_PREFIX + name)
    return 0.0 if i < 0 else float(model.sensor_interval[i, 0])


def _check_sampling(model: mujoco.MjModel, stride: int, controller) -> None:
    """A model whose engine sensors are computed every k steps (``load_model(sample_hz=...)``) serves
    open-loop scoring at that stride only."""
    period = sensor_period_s(model)
    if period <= 0.0:
        return
    dt = model.opt.timestep
    if controller is not None:
        need = observed_sensors(getattr(controller, "observes", None))
        if need is None:
            raise ParameterError(f"controller: this model computes its contact sensors every {period:g} s only "
                                 "(load_model(sample_hz=...)) and the controller observes every field: compile "
                                 "it without sample_hz")
        sampled = sorted(n for n in need if sensor_period_s(model, n) > 0.0)
        if sampled:
            raise ParameterError(f"controller: this model computes {', '.join(sampled)} every {period:g} s only "
                                 "and the controller observes them: compile it with "
                                 "load_model(..., every_step=observed_sensors(controller.observes))")
    if abs(period - stride * dt) > 1e-6 * dt:
        raise ParameterError(f"sample_hz={1.0 / (stride * dt):g}: this model computes its contact sensors at "
                             f"{1.0 / period:g} Hz (load_model(sample_hz=...)); valid: {1.0 / period:g}")


def _drop_textures(spec: mujoco.MjSpec) -> None:
    """Remove textures (and material references to them): the engine never renders, and every case
    copies the model (the scene's 512 x 3072 skybox was 4.7 MB of its 8.6 MB)."""
    for mat in spec.materials:
        mat.textures = [""] * len(mat.textures)
    for tex in list(spec.textures):
        spec.delete(tex)


@dataclass(frozen=True)
class _ModelInfo:
    free_joint: int
    free_body: int
    qpos_adr: int  # free joint qpos address
    robot_bodies: np.ndarray  # body ids of the free body's subtree
    floor_normal: np.ndarray
    floor_point: np.ndarray
    sensors: SensorLayout
    ground: PlaneGround | FieldGround


def _model_info(model: mujoco.MjModel) -> _ModelInfo:
    free = np.flatnonzero(model.jnt_type == mujoco.mjtJoint.mjJNT_FREE)
    if len(free) != 1:
        raise InputFileError(f"model has {len(free)} free joints; the engine needs exactly one (the robot base)")
    classes = classify_geoms(model)
    floors = np.flatnonzero(classes.floor)
    if len(floors) == 0:
        raise InputFileError("model has no world plane or heightfield geom (the floor)")
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    f = floors[0]
    normal = data.geom_xmat[f].reshape(3, 3)[:, 2].copy()
    layout = sensor_layout(model)
    if layout is None:
        raise InputFileError("model has no kneedesign contact sensors: compile it with kneedesign.sim.engine.load_model")
    free_body = int(model.jnt_bodyid[free[0]])
    ground = model_ground(model, int(f))
    return _ModelInfo(free_joint=int(free[0]), free_body=free_body, qpos_adr=int(model.jnt_qposadr[free[0]]),
                      robot_bodies=np.flatnonzero(model.body_rootid == free_body),
                      floor_normal=normal, floor_point=data.geom_xpos[f].copy(), sensors=layout,
                      ground=ground)


def _case_fields(base: mujoco.MjModel, info: _ModelInfo, case: Case, no_creep: bool) -> tuple[dict, bool]:
    """The model fields a case changes: {MjModel field or "opt.<name>": its value for the case} and
    whether the constants derived from the masses must be recomputed (``mj_setConst``). Raises
    ParameterError for a base mass that would not be positive."""
    out: dict = {}
    if no_creep:
        out["opt.cone"] = int(mujoco.mjtCone.mjCONE_ELLIPTIC)
        out["opt.impratio"] = NO_CREEP_IMPRATIO
    slope0 = float(case.slope_at(np.array(0.0))) + info.ground.incline_rad
    out["opt.gravity"] = gravity_vector(slope0, _gravity_heading(info, case))
    friction = base.geom_friction.copy()
    friction[:, 0] = case.friction
    out["geom_friction"] = friction
    if case.hold_kp_nm_rad is not None:
        # Position servos: gain kp on ctrl, bias (0, -kp, -kv) on (1, q, qdot).
        servo = (base.actuator_biastype == mujoco.mjtBias.mjBIAS_AFFINE) & np.isclose(base.actuator_biasprm[:, 1], -base.actuator_gainprm[:, 0])
        gain, bias = base.actuator_gainprm.copy(), base.actuator_biasprm.copy()
        gain[servo, 0] = case.hold_kp_nm_rad
        bias[servo, 1] = -case.hold_kp_nm_rad
        out["actuator_gainprm"], out["actuator_biasprm"] = gain, bias
    b = info.free_body
    if not case.base_mass_delta_kg:
        return out, False
    mass = base.body_mass[b]
    if mass + case.base_mass_delta_kg <= 0.0:
        raise ParameterError(f"Case.base_mass_delta_kg={case.base_mass_delta_kg}: base mass {mass:.3f} kg would be <= 0")
    inertia, masses = base.body_inertia.copy(), base.body_mass.copy()
    inertia[b] *= (mass + case.base_mass_delta_kg) / mass
    masses[b] = mass + case.base_mass_delta_kg
    out["body_inertia"], out["body_mass"] = inertia, masses
    return out, True


def _case_model(base: mujoco.MjModel, case_fields: tuple[dict, bool]) -> mujoco.MjModel:
    """A copy of ``base`` with a case's fields (:func:`_case_fields`)."""
    fields, set_const = case_fields
    m = copy.copy(base)
    for name, value in fields.items():
        if name.startswith("opt."):
            setattr(m.opt, name[4:], value)
        else:
            getattr(m, name)[:] = value
    if set_const:
        mujoco.mj_setConst(m, mujoco.MjData(m))
    return m


class _CaseView:
    """A held case's model without a copy: its fields (:func:`_case_fields`) over the base model's,
    for scoring (``body_mass``, the servo gains); ``fields`` and ``set_const`` go to the native batch."""

    def __init__(self, base: mujoco.MjModel, fields: dict, set_const: bool):
        self.base, self.fields, self.set_const = base, fields, set_const

    def __getattr__(self, name: str):  # only for names the view does not hold itself
        fields = self.__dict__["fields"]
        return fields[name] if name in fields else getattr(self.__dict__["base"], name)


def _initial_state(model: mujoco.MjModel, info: _ModelInfo, case: Case,
                   data: mujoco.MjData | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Full-physics initial state and the constant ctrl vector of a case (``data``: a scratch MjData of
    the model to reuse; it is reset first). The state depends on the model's structure and qpos0 only,
    so the base model serves for every case."""
    if data is None:
        data = mujoco.MjData(model)
    else:
        mujoco.mj_resetData(model, data)
    ctrl = np.zeros(model.nu)
    if case.posture is not None:
        targets = dict(case.posture.q_rad)
        for a in range(model.nu):
            if model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
                continue
            jname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, int(model.actuator_trnid[a, 0]))
            if jname in targets:
                ctrl[a] = targets[jname]
        for jname, q in list(targets.items()) + list(case.joint_noise_rad):
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, jname)
            if jid < 0:
                raise ParameterError(f"posture {case.posture.name}: joint {jname!r} not in the model")
        for jname, q in targets.items():
            data.qpos[model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, jname)]] = q
        for jname, dq in case.joint_noise_rad:
            data.qpos[model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, jname)]] += dq
        a = info.qpos_adr
        data.qpos[a:a + 3], data.qpos[a + 3:a + 7] = _start_pose(info, case, case.posture.base_height_m + INITIAL_DROP_M)
    elif info.ground.hfield:  # no posture: the MJCF's start height above its floor plane (z = 0), on the terrain
        a = info.qpos_adr
        height = float(model.qpos0[a + 2])
        data.qpos[a:a + 3], data.qpos[a + 3:a + 7] = _start_pose(info, case, height)
    data.ctrl[:] = ctrl
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, state, spec)
    return state, ctrl


def _gravity_heading(info: _ModelInfo, case: Case) -> float:
    """Heading that rotates gravity: the case's on the plane; 0 on heightfields (uphill +x), where
    the robot is yawed instead. (On a heightfield in its slope frame, gravity also carries the
    terrain's incline: ``info.ground.incline_rad``.)"""
    return case.heading_rad if not info.ground.hfield else 0.0


def _start_pose(info: _ModelInfo, case: Case, height_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Base position and quaternion at the start: ``height_m`` along the ground normal above the origin;
    on heightfields above the terrain's start plane (fitted around the origin, raised to its highest
    point there), aligned with its normal and yawed by the heading."""
    if not info.ground.hfield:
        return info.floor_point + info.floor_normal * height_m, np.array([1.0, 0.0, 0.0, 0.0])
    point, n = info.ground.start_plane()
    pos = point + n * height_m
    yaw = np.array([math.cos(case.heading_rad / 2), 0.0, 0.0, math.sin(case.heading_rad / 2)])
    axis = np.cross([0.0, 0.0, 1.0], n)
    s, c = np.linalg.norm(axis), n[2]
    if s < ZERO_NORM:
        return pos, yaw
    ang = math.atan2(s, c)
    tilt = np.concatenate([[math.cos(ang / 2)], math.sin(ang / 2) * axis / s])
    quat = np.empty(4)
    mujoco.mju_mulQuat(quat, tilt, yaw)
    return pos, quat


def _xfrc_schedule(model: mujoco.MjModel, info: _ModelInfo, case: Case, t_step: np.ndarray):
    """(nstep, nbody, 6) xfrc_applied for the tilt ramp and the push, or None when not needed."""
    need_tilt = case.tilt_rate_rad_s > 0.0
    if not need_tilt and case.push is None:
        return None
    xfrc = np.zeros((len(t_step), model.nbody, 6))
    if need_tilt:
        h, inc = _gravity_heading(info, case), info.ground.incline_rad
        dg = gravity_vector(case.slope_at(t_step) + inc, h) - gravity_vector(case.slope_at(np.array(0.0)) + inc, h)
        xfrc[:, :, :3] = dg[:, None, :] * model.body_mass[None, :, None]
    if case.push is not None:
        on = (t_step >= case.push.start_s) & (t_step < case.push.start_s + case.push.duration_s)
        xfrc[on, info.free_body, :3] += np.asarray(case.push.force_n)
    return xfrc


@dataclass(frozen=True)
class PreparedCases:
    """The engine's per-case models and initial conditions (for benchmarks and custom loops).

    Attributes:
        models: one compiled model per case (gravity, friction, gains and mass of the case).
        states: (B, nstate) full physics initial states.
        ctrls: (B, nu) initial controls (the posture targets).
        io: where the robot's state and joints live (:class:`kneedesign.sim.closedloop.RobotIO`).
        shared: the same case models as the base model and each case's fields
            (:class:`kneedesign.sim.closedloop.SharedModel`, for ``run_closed_loop(shared=...)``).
    """

    models: tuple
    states: np.ndarray
    ctrls: np.ndarray
    io: RobotIO
    shared: SharedModel | None = None


def prepare_cases(model, cases: Sequence[Case], trace: bool = True, no_creep: bool = True, terrain=None,
                  terrain_seed: int = 0) -> PreparedCases:
    """Case models and initial states of ``cases`` as :func:`run_cases` builds them (no xfrc schedules)."""
    base = load_model(model, trace=trace, terrain=terrain, terrain_seed=terrain_seed)
    info = _model_info(base)
    fields = tuple(_case_fields(base, info, c, no_creep) for c in cases)
    out = [(_case_model(base, f),) for f in fields]
    out = [(m,) + _initial_state(m, info, c) for (m,), c in zip(out, cases)]
    return PreparedCases(models=tuple(o[0] for o in out), states=np.stack([o[1] for o in out]),
                         ctrls=np.stack([o[2] for o in out]), io=robot_io(base, info.free_joint, info.sensors),
                         shared=SharedModel(base, fields))


# ---------------------------------------------------------------------------------------- runner
def run_cases(model, cases: Sequence[Case], sample_hz: float = 100.0, duration_s: float = 4.0,
              nthread: int | None = None, keep_trace: bool = False, no_creep: bool = True,
              controller: Controller | None = None, stats: dict | None = None,
              terrain=None, terrain_seed: int = 0, slope_frame: bool = False,
              limb_contacts: bool = False, records: dict | None = None,
              controls: list | None = None) -> list[CaseResult]:
    """Simulate every case of one model and score it. See the module docstring.

    Args:
        model: MJCF path, MjSpec or MjModel.
        cases: the scenarios.
        sample_hz: rate at which contacts and margins are evaluated [Hz]; rounded to whole steps.
        duration_s: simulated time per case [s].
        nthread: rollout threads (default: os.cpu_count()).
        keep_trace: attach the sampled :class:`Trace` to each result.
        no_creep: set elliptic friction cones with impratio = NO_CREEP_IMPRATIO on every case model.
            MuJoCo's default soft pyramidal friction lets a loaded contact creep (a box on a 10 deg
            ramp with mu = 0.8 drifts by centimetres), which would read as sliding on the tilt table.
        controller: None holds each posture open-loop (one rollout per batch); a
            :class:`kneedesign.sim.control.Controller` is called every ``1 / controller.control_hz``
            seconds for each batch (:mod:`kneedesign.sim.closedloop`). A
            :class:`~kneedesign.sim.control.HoldController` gives the open-loop results bit for bit.
        stats: if given, filled with wall times [s]: ``step_s``, ``controller_s``, ``observe_s``,
            ``score_s`` (closed loop) and the step count ``steps``.
        terrain, terrain_seed, slope_frame: the ground (a :mod:`kneedesign.sim.terrain` terrain, its
            seed, and whether its constant incline is left to gravity; default: the model's, the plane
            for an MJCF; :mod:`kneedesign.sim.ground`). Heights, tilt and "uphill" are measured on it.
        limb_contacts: compile the per-foot and per-knee contact sensors also for held postures
            without a trace, so that the contact metrics (``slip_m``, contact fractions, switches,
            knee force) are filled. Closed loops and traces always have them. They cost about 10 % of
            the rollout (measured: 8 held cases, CPU time, traced / untraced 1.11), hence off by default.
        records: memory for the records (states and sensor rows, 39 MB for 8 held cases of 4 s),
            reused from one call to the next: an empty dict the caller keeps and passes again, from one
            thread at a time (a sweep lane). Writing into fresh memory cost ~7 % of a batch's stepping
            (the kernel maps and zeroes its pages); results never refer to it. None allocates anew.
        controls: if given, extended with each case's (nstep + 1, nu) actuator controls as stepped, in case
            order (None for an error row): the controller's held targets in a closed loop, the posture for a
            hold. A raw ``mujoco.rollout`` replaying them steps the same motion (benchmarks).
    """
    if not cases:
        return []
    if not (0.0 < sample_hz <= 10_000.0):
        raise ParameterError(f"sample_hz={sample_hz}: valid range (0, 10000]")
    if not (0.0 < duration_s <= 600.0):
        raise ParameterError(f"duration_s={duration_s}: valid range (0, 600]")
    limbs = keep_trace or controller is not None or limb_contacts
    observed = None if controller is None else observed_sensors(getattr(controller, "observes", None))
    base = load_model(model, trace=limbs, terrain=terrain, terrain_seed=terrain_seed, slope_frame=slope_frame,
                      sample_hz=sample_hz if controller is None or observed is not None else None,
                      every_step=observed or frozenset())
    info = _model_info(base)
    if limbs and not info.sensors.traced:
        raise ParameterError("keep_trace=True, limb_contacts=True and closed-loop control need a model compiled by "
                             "load_model(..., trace=True)")
    dt = base.opt.timestep
    if sample_hz * dt > 1.0 + 1e-9:  # a sample is a whole number of steps: no faster than the physics
        raise ParameterError(f"sample_hz={sample_hz:g} is above the physics rate: valid (0, {1.0 / dt:g}] "
                             f"(timestep {dt:g} s)")
    nstep = max(1, int(round(duration_s / dt)))
    stride = _sample_stride(sample_hz, dt)
    _check_sampling(base, stride, controller)
    period = None
    if controller is not None:
        hz = float(controller.control_hz)
        if not (0.0 < hz <= 1.0 / dt):
            raise ParameterError(f"controller control_hz={hz:g}: valid (0, {1.0 / dt:g}] (the physics rate)")
        period = max(1, int(round(1.0 / (hz * dt))))
    # One step more than the duration: the sensor row of step nstep + 1 describes the final state.
    t_step = dt * np.arange(1, nstep + 2)  # time after each recorded step

    results: list[CaseResult | None] = [None] * len(cases)
    stepped_ctrl: list[np.ndarray | None] = [None] * len(cases)
    prepared = []
    scratch = mujoco.MjData(base)
    for i, case in enumerate(cases):
        try:
            fields = _case_fields(base, info, case, no_creep)
            if controller is None and case.tilt_rate_rad_s <= 0.0 and case.push is None:
                # held posture: the case's fields go to a native batch of the base model (no copy)
                m, xfrc = _CaseView(base, *fields), None
            else:  # a copy for the rollout, the controller and scoring (a closed loop steps base with the fields)
                m = _case_model(base, fields)
                xfrc = _xfrc_schedule(m, info, case, t_step - dt)  # control of step k acts from t_k - dt
            state0, ctrl = _initial_state(base, info, case, scratch)
            prepared.append((i, m, state0, ctrl, xfrc, fields))
        except ParameterError as exc:
            results[i] = CaseResult(case=case, status="error", reason=str(exc))

    # Cases with and without xfrc controls go through separate rollout calls (different control specs).
    nthread = nthread or os.cpu_count() or 1
    # Chunks bound the memory of the records (cases x steps x (state + sensor data)).
    case_bytes = 8 * (nstep + 1) * (mujoco.mj_stateSize(base, mujoco.mjtState.mjSTATE_FULLPHYSICS) - base.nhistory
                                    + base.nsensordata)
    chunk = max(1, min(MAX_BATCH_CASES, MAX_BATCH_BYTES // case_bytes))
    by_spec = [[p for p in prepared if p[4] is None], [p for p in prepared if p[4] is not None]]
    groups = [g[i:i + chunk] for g in by_spec for i in range(0, len(g), chunk)]
    timing = {"step_s": 0.0, "controller_s": 0.0, "observe_s": 0.0, "score_s": 0.0, "steps": 0}
    io = robot_io(base, info.free_joint, info.sensors)  # the structure scoring reads: the same for every case
    lanes = Lanes(nthread) if controller is not None else None
    try:
        for group in groups:
            t0 = time.perf_counter()
            if controller is None:
                held = isinstance(group[0][1], _CaseView)
                states, sensordata = (_batch_rollout(base, group, nstep + 1, nthread, scratch, records) if held
                                      else _rollout(group, nstep + 1, nthread))
                ctrls = [np.broadcast_to(p[3], (nstep + 1, base.nu)) for p in group]
                timing["step_s"] += time.perf_counter() - t0
            else:
                rec = _closed_loop(lanes, base, group, nstep + 1, period, controller, cases, info, t_step - dt,
                                   stride, records)
                states, sensordata, ctrls = rec.states, rec.sensordata, rec.ctrl
                for k in ("step_s", "controller_s", "observe_s"):
                    timing[k] += getattr(rec, k)
            timing["steps"] += len(group) * (nstep + 1)
            t0 = time.perf_counter()
            for (i, m, *_), traj, sens, ctrl in zip(group, states, sensordata, ctrls):
                results[i] = _score(m, info, cases[i], traj[:nstep], sens, stride, keep_trace, ctrl, io)
                stepped_ctrl[i] = ctrl
            timing["score_s"] += time.perf_counter() - t0
    finally:
        if lanes is not None:
            lanes.close()
    if stats is not None:
        stats.update(timing)
    if controls is not None:
        controls.extend(stepped_ctrl)
    return results  # type: ignore[return-value]


def _closed_loop(lanes: Lanes, base: mujoco.MjModel, group, nstep: int, period: int, controller: Controller,
                 cases: Sequence[Case], info: _ModelInfo, t_control: np.ndarray, stride: int,
                 records: dict | None) -> ClosedLoopRecord:
    """Run one group (same control spec) under ``controller``; ``t_control`` is the time at which
    each step's control starts acting (length >= nstep). The lanes step ``base`` with each case's fields
    (:class:`~kneedesign.sim.closedloop.SharedModel`); the case models serve the controller. Sensor rows
    are recorded at the sample ``stride`` only (what :func:`_score` reads), into ``records``' memory."""
    models = [p[1] for p in group]
    m0 = models[0]
    io = robot_io(m0, info.free_joint, info.sensors)
    starts = t_control[:nstep:period]
    gravity = []
    command = []
    for p in group:
        c = cases[p[0]]
        g = gravity_vector(c.slope_at(starts) + info.ground.incline_rad, _gravity_heading(info, c))
        gravity.append(g / np.linalg.norm(g, axis=-1, keepdims=True))
        command.append(c.command_at(starts))
    xfrc = None if group[0][4] is None else np.stack([p[4][:nstep] for p in group])
    return run_closed_loop(lanes, models, np.stack([p[2] for p in group]), np.stack([p[3] for p in group]), xfrc,
                           nstep, period, controller, [cases[p[0]] for p in group], io, np.stack(gravity),
                           np.stack(command), info.ground, shared=SharedModel(base, tuple(p[5] for p in group)),
                           sensor_stride=stride, records=records, history=False)


def _batch_rollout(base: mujoco.MjModel, group, nstep: int, nthread: int,
                   scratch: mujoco.MjData | None = None, records: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """As :func:`_rollout` for held cases (no xfrc controls) whose models are :class:`_CaseView`: one
    ``mujoco.batch.Batch`` of ``base`` with the cases' fields per simulation (``mj_setConst`` where a
    case changes masses) instead of a model copy per case (30 ms each for the paper design, as much as
    scoring). Same records bit for bit (``tests/test_sim_engine_batch.py``)."""
    from mujoco.batch import Batch

    n = len(group)
    batch = Batch(base, n, nthread=max(1, min(nthread, n)))
    set_case_fields(batch, base, [p[5] for p in group])
    data = scratch if scratch is not None else mujoco.MjData(base)
    full, integration = mujoco.mjtState.mjSTATE_FULLPHYSICS, mujoco.mjtState.mjSTATE_INTEGRATION
    if batch.nstate != mujoco.mj_stateSize(base, integration):  # pragma: no cover - a MuJoCo change
        raise RuntimeError("mujoco.batch state rows are not mjSTATE_INTEGRATION")
    for k, p in enumerate(group):  # the initial state as rollout sets it: zero warmstart, the case's ctrl
        mujoco.mj_resetData(base, data)
        mujoco.mj_setState(base, data, p[2], full)
        data.ctrl[:] = p[3]
        mujoco.mj_getState(base, data, batch.state[k], integration)
    # the records: full physics but the sensors' history (load_model(sample_hz=...)), which scoring never reads
    record = record_spec(history=False)
    key = (n, nstep, mujoco.mj_stateSize(base, record), base.nsensordata)
    reuse = records.get(key) if records is not None else None
    out = batch.rollout(nstep, record=(record, "sensordata"), out=reuse)
    if records is not None and reuse is None:  # keep one set of arrays: the next batch has the same shapes
        records.clear()
        records[key] = out
    return out[record], out["sensordata"]


def _rollout(group, nstep: int, nthread: int) -> tuple[np.ndarray, np.ndarray]:
    """Recorded states (cases, nstep, nstate) and sensor data (cases, nstep, nsensordata) of a group."""
    models = [p[1] for p in group]
    nu = models[0].nu
    with_xfrc = group[0][4] is not None
    spec = mujoco.mjtState.mjSTATE_CTRL
    if with_xfrc:
        spec |= mujoco.mjtState.mjSTATE_XFRC_APPLIED
        control = np.concatenate([np.broadcast_to(p[3], (nstep, nu))[None] for p in group], axis=0)
        control = np.concatenate([control, np.stack([p[4].reshape(nstep, -1) for p in group])], axis=2)
    else:
        control = np.stack([np.broadcast_to(p[3], (1, nu)) for p in group])
    initial = np.stack([p[2] for p in group])
    datas = [mujoco.MjData(models[0]) for _ in range(min(nthread, len(group)))]
    warm = np.zeros((len(group), models[0].nv))
    with mujoco.rollout.Rollout(nthread=len(datas) if len(datas) > 1 else 0) as pool:
        states, sensordata = pool.rollout(models, datas, initial, control, control_spec=int(spec), nstep=nstep,
                                          initial_warmstart=warm)
    return without_history(models[0], states), sensordata  # as _batch_rollout records them


def _score(m: mujoco.MjModel, info: _ModelInfo, case: Case, traj: np.ndarray, sens: np.ndarray, stride: int,
           keep_trace: bool, ctrl: np.ndarray | None = None, io: RobotIO | None = None) -> CaseResult:
    """Sample, score and detect divergence / tilt-table failure for one recorded trajectory.

    ``sens[j]`` was computed by MuJoCo at the start of step j + 1, at the state ``traj[j - 1]`` (the
    state after step j) with the controls of step j + 1 (``ctrl[j]``); samples are the rows j = stride,
    2 stride, ... up to ``len(traj)`` (time j dt), so ``sens`` has one row more than ``traj``.
    """
    nq, nv = m.nq, m.nv
    t_all = traj[:, 0]
    qpos = traj[:, 1:1 + nq]
    qvel = traj[:, 1 + nq:1 + nq + nv]
    bad_at, diverged = _first_bad_step(t_all, traj, qvel)
    if bad_at is not None and case.tilt_rate_rad_s <= 0.0:
        return CaseResult(case=case, status="diverged", reason=diverged)
    n_good = len(traj) if bad_at is None else bad_at  # tilt table: score what came before

    # Base tilt from the recorded quaternions at every step: angle of base z from the floor normal.
    a = info.qpos_adr
    quat = qpos[:, a + 3:a + 7]
    quat = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    zaxis = np.stack([2 * (quat[:, 1] * quat[:, 3] + quat[:, 0] * quat[:, 2]),
                      2 * (quat[:, 2] * quat[:, 3] - quat[:, 0] * quat[:, 1]),
                      1 - 2 * (quat[:, 1] ** 2 + quat[:, 2] ** 2)], axis=1)
    ground = info.ground
    tilt_all = np.arccos(np.clip(ground.cos_tilt(zaxis, qpos[:, a:a + 3]), -1.0, 1.0))

    # Sensor rows and their states (rows - 1). A step that diverged may have reset MuJoCo after its
    # forward pass, so the row of the first bad step is not used either.
    last_row = min(n_good if bad_at is None else n_good - 1, len(sens) - 1)
    rows = np.arange(stride, last_row + 1, stride)
    idx = rows - 1
    if len(idx) == 0:
        return CaseResult(case=case, status="diverged", reason=diverged)
    mass = float(m.body_mass[info.robot_bodies].sum())
    sd = sens[rows]
    lay = info.sensors
    gc = ground_contacts_from_sensors(sd, lay, mass * G_M_S2)
    com = sd[:, lay.com_adr:lay.com_adr + 3]
    com_vel = sd[:, lay.com_vel_adr:lay.com_vel_adr + 3]
    t = t_all[idx]
    gia = -(gc.force_n + _push_at(case, t)) / mass
    foot, knee, base_c = gc.foot, gc.knee, gc.base
    contacts = gc.points_m
    mg = margins_batch(contacts, com, gia)
    height = ground.height_above(com)
    scored = t >= case.settle_s - TIME_EDGE_S
    if not scored.any():
        if diverged:
            return CaseResult(case=case, status="diverged", reason=diverged)
        return CaseResult(case=case, status="error", reason=f"no sample after settle_s={case.settle_s} s")
    ref = com[np.argmax(scored)]
    n_ref = ground.normal_at(ref)
    planar = (com - ref) - np.outer((com - ref) @ n_ref, n_ref)
    drift = np.where(scored, np.linalg.norm(planar, axis=1), 0.0)
    tilt = tilt_all[idx]
    slope = case.slope_at(t)

    failure_mode = None
    failure_slope = None
    tumbled_all = tilt_all[:n_good] > TUMBLE_TILT_RAD
    base_hit = base_c
    reason = ""
    if case.tilt_rate_rad_s > 0.0:
        dt_sample = stride * m.opt.timestep
        speed = np.zeros(len(t))
        speed[1:] = np.linalg.norm(np.diff(planar, axis=0), axis=1) / dt_sample
        failure_mode, failure_slope, stop = _tilt_failure(scored, mg.giim, drift, speed, tilt, slope, dt_sample)
        if stop is None and diverged:
            return CaseResult(case=case, status="diverged", reason=diverged)
        if stop is not None:  # metrics up to the failure only
            scored = scored & (t <= t[stop])
            tumbled_all = tumbled_all[: idx[stop] + 1]
            base_hit = base_c[: stop + 1]
            if diverged:
                reason = f"after the failure: {diverged}"
    giim = mg.giim[scored]
    values = {
        "cog_height_m": float(height[scored].mean()),
        "giim_min_rad": float(giim.min()), "giim_mean_rad": float(giim.mean()),
        "giim_p5_rad": float(np.percentile(giim, 5)),
        "giam_min": float(mg.giam[scored].min()), "reward_mean": float(mg.reward[scored].mean()),
        "base_contact": bool(base_hit.any()), "tumbled": bool(tumbled_all.any()),
        "com_drift_m": float(drift[scored].max()),
    }
    # Gait metrics (kneedesign.sim.gait): base velocities in the base frame, commands, per-limb contacts, torques.
    io = robot_io(m, info.free_joint, lay) if io is None else io
    v = io.qvel_adr
    rot = quat_to_mat(qpos[idx, a + 3:a + 7])
    lin_w = qvel[idx, v:v + 3]
    lin_b = (rot.transpose(0, 2, 1) @ lin_w[:, :, None])[:, :, 0]
    yaw_rate = qvel[idx, v + 5]
    command = case.command_at(t)
    uphill = ground.uphill(case.heading_rad)
    limbs = limb_contacts_from_sensors(sd, lay) if lay.traced else None
    point_vel = knee_force = None
    if limbs is not None:
        point_vel = np.concatenate([limbs.contact_point_velocity("foot"), limbs.contact_point_velocity("knee")], axis=1)
        n_limb = ground.normal_at(np.concatenate([limbs.foot_centroid_m, limbs.knee_centroid_m], axis=1))
        knee_force = (limbs.knee_force_n * n_limb[:, 4:]).sum(axis=-1)
    torques = None if ctrl is None else joint_torques(m, io, qpos[idx], qvel[idx], np.asarray(ctrl)[rows])
    joint_vel = qvel[idx][:, io.joint_dof_adr]
    values.update(gait_values(
        t, scored, mg.giim, com, uphill, lin_b, yaw_rate, command, foot if lay.traced else None,
        knee if lay.traced else None, point_vel, n_limb if limbs is not None else ground.normal_at(ref), knee_force,
        None if torques is None else torques[0], joint_vel, None if torques is None else torques[1], mass * G_M_S2))
    result = CaseResult(case=case, status="ok", reason=reason, values=values,
                        failure_mode=failure_mode, failure_slope_rad=failure_slope)
    if keep_trace:
        result = replace(result, trace=Trace(
            t_s=t, slope_rad=slope, giim_rad=mg.giim, giam_m_s2=mg.giam, reward_rad=mg.reward,
            cog_height_m=height, com_drift_m=drift, tilt_rad=tilt, foot=foot, knee=knee, base_contact=base_c,
            other_contact=gc.other,
            gia_m_s2=gia, com_m=com, com_vel_m_s=com_vel, contacts_m=contacts, qpos=qpos[idx].copy(),
            base_pos_m=qpos[idx, a:a + 3].copy(), base_quat_wxyz=qpos[idx, a + 3:a + 7].copy(),
            base_lin_vel_m_s=lin_w.copy(), joint_names=io.joint_names, joint_pos_rad=qpos[idx][:, io.joint_qpos_adr],
            joint_vel_rad_s=joint_vel,
            joint_target_rad=None if ctrl is None else np.asarray(ctrl)[rows][:, io.joint_actuator],
            joint_torque_nm=None if torques is None else torques[0], command=command,
            knee_force_n=knee_force, foot_force_w_n=None if limbs is None else np.nan_to_num(limbs.foot_force_n),
            knee_force_w_n=None if limbs is None else np.nan_to_num(limbs.knee_force_n)))
    return result


def _push_at(case: Case, t_s: np.ndarray) -> np.ndarray:
    """(K, 3) world push force on the base acting from the times ``t_s`` [N]."""
    t_s = np.asarray(t_s, float)
    p = case.push
    if p is None:
        return np.zeros((len(t_s), 3))
    on = (p.start_s <= t_s) & (t_s < p.start_s + p.duration_s)
    return on[:, None] * np.asarray(p.force_n, float)[None, :]


def _first_bad_step(t_all: np.ndarray, traj: np.ndarray, qvel: np.ndarray) -> tuple[int | None, str]:
    """Index of the first diverged recorded step and why, or (None, "")."""
    # the common case in three reductions: a non-finite value makes the sum non-finite (an overflow of finite
    # values too, and then the full checks below decide), and with every state finite no row is fast if the
    # largest |qvel| is not (the per-row checks took 20 % of a trotting case's scoring)
    if (np.isfinite(traj.sum()) and not (np.diff(t_all) <= 0.0).any()
            and not (len(qvel) and np.abs(qvel).max() > MAX_SPEED)):
        return None, ""
    finite = np.all(np.isfinite(traj), axis=1)
    reset = np.zeros(len(t_all), bool)
    reset[1:] = np.diff(t_all) <= 0.0
    fast = np.zeros(len(t_all), bool)
    fast[finite] = np.max(np.abs(qvel[finite]), axis=1) > MAX_SPEED
    checks = [(~finite, "non-finite state"), (reset, "MuJoCo reset the simulation (bad acceleration)"),
              (fast, f"|qvel| above {MAX_SPEED:g}")]
    first = [(int(np.argmax(flag)), text) for flag, text in checks if flag.any()]
    if not first:
        return None, ""
    k, text = min(first)
    t_bad = t_all[k - 1] if k > 0 else 0.0
    return k, f"{text} after t={t_bad:.3f} s"


def _tilt_failure(scored, giim, drift, speed, tilt, slope, dt_sample):
    """First failure on the tilt table: (mode, onset slope [rad], sample index) or (None, None, None).

    Tumble: GIIM < 0 held for GIIM_HOLD_S (onset = first sample of that run) or base tilt past
    TUMBLE_TILT_RAD (onset = that sample). Slide: CoM drift > SLIP_FAIL_M (onset = the last sample before
    it whose in-plane CoM speed was below SLIP_ONSET_SPEED_M_S). The earlier detection wins.
    """
    hold = max(1, int(round(GIIM_HOLD_S / dt_sample)))
    neg = (giim < 0.0) & scored
    tumble_at = None
    run = 0
    for k in range(len(neg)):
        run = run + 1 if neg[k] else 0
        if run >= hold:
            tumble_at = (k, k - hold + 1)  # (detected, onset)
            break
    tilted = np.flatnonzero((tilt > TUMBLE_TILT_RAD) & scored)
    if len(tilted) and (tumble_at is None or tilted[0] < tumble_at[0]):
        tumble_at = (int(tilted[0]), int(tilted[0]))
    slid = np.flatnonzero((drift > SLIP_FAIL_M) & scored)
    slide_at = None
    if len(slid):
        k = int(slid[0])
        calm = np.flatnonzero((speed[:k] < SLIP_ONSET_SPEED_M_S) & scored[:k])
        slide_at = (k, int(calm[-1]) if len(calm) else k)
    if tumble_at is None and slide_at is None:
        return None, None, None
    if slide_at is None or (tumble_at is not None and tumble_at[0] <= slide_at[0]):
        return "tumble", float(slope[tumble_at[1]]), tumble_at[0]
    return "slide", float(slope[slide_at[1]]), slide_at[0]


# ------------------------------------------------- public pieces of run_cases (raw-rollout baselines)
class CaseSetup(NamedTuple):
    """What run_cases steps for one case: the case's model copy, its initial full-physics state, the
    constant ctrl vector, the xfrc_applied schedule ((nstep, nbody, 6), or None without a tilt ramp or
    a push) and nstep, the steps to roll out (one more than duration / timestep: the last sensor row
    describes the final state)."""

    model: mujoco.MjModel
    state: np.ndarray
    ctrl: np.ndarray
    xfrc: np.ndarray | None
    nstep: int


def case_setups(model, cases: Sequence[Case], duration_s: float = 4.0, no_creep: bool = True,
                physics: mujoco.MjModel | None = None) -> list[CaseSetup]:
    """The per-case inputs run_cases gives mujoco.rollout, for benchmarks that step them themselves.

    Args:
        model: as for :func:`run_cases` (a model from :func:`load_model` is used as is).
        cases: the scenarios; a bad one raises ParameterError (run_cases reports it as an error row).
        duration_s: simulated time per case [s].
        no_creep: as for :func:`run_cases`.
        physics: optionally the same MJCF compiled without the engine's sensors
            (``mujoco.MjModel.from_xml_path``): the case models are copies of it instead, i.e. the
            file's own physics and sensors (the raw-rollout baseline).
    """
    base = load_model(model)
    info = _model_info(base)
    src = base if physics is None else physics
    if (src.nbody, src.nq, src.nv, src.nu) != (base.nbody, base.nq, base.nv, base.nu):
        raise ParameterError("case_setups: physics= must be the same MJCF as model (bodies, joints, actuators)")
    dt = base.opt.timestep
    nstep = max(1, int(round(duration_s / dt)))
    t_step = dt * np.arange(1, nstep + 2) - dt  # as run_cases: control of step k acts from t_k - dt
    out = []
    for case in cases:
        m = _case_model(src, _case_fields(src, info, case, no_creep))
        state, ctrl = _initial_state(m, info, case)
        out.append(CaseSetup(m, state, ctrl, _xfrc_schedule(m, info, case, t_step), len(t_step)))
    return out


def score_rollouts(setups: Sequence[CaseSetup], cases: Sequence[Case], states: np.ndarray, sensordata: np.ndarray,
                   sample_hz: float = 100.0, keep_trace: bool = False) -> list[CaseResult]:
    """Score recorded rollouts as run_cases does: ``states`` (cases, nstep, nstate) and ``sensordata``
    (cases, nstep, nsensordata) from mujoco.rollout of :func:`case_setups` made without ``physics``."""
    if not (0.0 < sample_hz <= 10_000.0):
        raise ParameterError(f"sample_hz={sample_hz}: valid range (0, 10000]")
    if not setups:
        return []
    info = _model_info(setups[0].model)
    if keep_trace and not info.sensors.traced:
        raise ParameterError("keep_trace=True needs a model compiled by load_model(..., trace=True)")
    stride = _sample_stride(sample_hz, setups[0].model.opt.timestep)
    _check_sampling(setups[0].model, stride, None)
    return [_score(s.model, info, c, traj[:s.nstep - 1], sens, stride, keep_trace,
                   np.broadcast_to(s.ctrl, (s.nstep, len(s.ctrl))))
            for s, c, traj, sens in zip(setups, cases, states, sensordata)]


__all__ = ["Case", "CaseResult", "CaseSetup", "Posture", "PreparedCases", "Push", "Trace", "case_setups",
           "gravity_vector", "load_model", "prepare_cases", "run_cases", "score_rollouts"]

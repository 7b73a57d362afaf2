"""Closed-loop stepping: a batch of cases advanced one control period at a time, the controller
called between periods for the whole batch.

Method. Every control period, the cases of a lane are stepped ``period`` physics steps by one call of
a single-threaded ``mujoco.batch.Batch`` (``Batch.rollout``) that holds each case's
``mjSTATE_INTEGRATION`` row: its full physics state, its controls and the solver warmstart
``qacc_warmstart`` where its last period ended, so nothing is lost between periods. The targets are
held (zero-order hold) in the rows' ``ctrl``; cases with tilt/push forces get them per step as
controls. The states and sensor rows are copied into the batch's record arrays exactly where one
open-loop rollout would put them. The batch is dealt round-robin to ``nthread`` lanes (the calling
thread and ``nthread - 1`` persistent helper threads; the batch call releases the GIL while it
steps, so one lane's Python (observation, controller) overlaps the other's stepping), and each lane
runs the loop of its sub-batch on its own: between periods :func:`observe` builds one
:class:`~kneedesign.sim.control.Observation` of its cases (numpy over them) and its copy of the
controller is called once.

Why not one ``mujoco.rollout`` call per case and period (the previous method): Python work and a call
per case and period, which add up at the crawl's 250 Hz.
Why not one ``Rollout(nthread)`` call per period over the batch: its pool keeps one MjData per
thread, not per case, so each case's final ``qacc_warmstart`` is lost between calls. Restarting
the solver cold every period moved a 2 s crawl trajectory by 1.5 mm (measured), so held postures
would no longer reproduce the open-loop engine. With the warmstart carried in the batch rows, a held
posture gives bit-identical states, sensor rows and metrics (a test checks it).

MuJoCo warnings: a single rollout stops stepping a trajectory after a warning and repeats its last
state; a case whose warning counters rise here is frozen the same way for the rest of the run.
"""

from __future__ import annotations

import copy
import itertools
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Callable, Sequence

import mujoco
import mujoco.rollout
import numpy as np

from kneedesign.errors import ParameterError
from kneedesign.sim.contacts import SensorLayout
from kneedesign.sim.control import Controller, Observation


_STATS_LOCK = threading.Lock()


class Lanes:
    """``nthread`` stepping lanes: the calling thread plus ``nthread - 1`` persistent helper threads.
    Each sub-batch a lane runs steps in its own single-threaded ``mujoco.batch.Batch`` (one native
    call per control period for all its cases; it releases the GIL while it steps), kept between
    calls for sub-batches of the same size and model layout. Use as a context manager."""

    def __init__(self, nthread: int):
        self.nthread = max(1, int(nthread))
        self._pool = ThreadPoolExecutor(self.nthread - 1, thread_name_prefix="kneedesign-lane") if self.nthread > 1 else None
        self._batches: dict[int, tuple] = {}  # key -> (layout, Batch, its model, the fields it expanded)

    def map(self, fn: Callable[[object, int], None], n: int) -> None:
        """Call ``fn(self, i)`` for i in range(n), dealt dynamically to the lanes; re-raises errors."""
        counter = itertools.count()

        def lane(k: int) -> None:
            while (i := next(counter)) < n:
                fn(self, i)

        futures = [self._pool.submit(lane, k) for k in range(1, min(self.nthread, n))] if self._pool else []
        try:
            lane(0)
        finally:
            for f in futures:
                f.result()

    def batch(self, key: int, models: Sequence[mujoco.MjModel], shared: "SharedModel | None" = None):
        """A single-threaded ``mujoco.batch.Batch`` running ``models`` (one simulation each) for sub-batch
        ``key``; reused when the previous one for ``key`` had as many simulations of the same layout
        (building one copies the model: 25 ms for the paper design). Its state rows are the caller's to set.

        ``shared``: the batch runs one copy of ``shared.base`` with each simulation's fields
        (:func:`set_case_fields`) instead of the case models: the same physics bit for bit, and the
        simulations share the model's memory (meshes, collision data), which the lane's calls switch
        between every period. Measured on the paper design's crawl (48 cases, one thread, 2 steps per
        call): native stepping 13.4 -> 11.2 s."""
        from mujoco.batch import Batch

        m0 = models[0] if shared is None else shared.base
        sig = (len(models), m0.nq, m0.nv, m0.nu, m0.na, m0.nbody, m0.nsensordata, shared is None)
        got = self._batches.get(key)
        if got is not None and got[0] == sig and (shared is None or got[2] is shared.base):
            sig, batch, _, names = got
            try:
                if shared is None:
                    batch.set_models(list(models))
                else:
                    self._batches[key] = (sig, batch, m0, set_case_fields(batch, m0, shared.fields, names))
                return batch
            except ValueError:  # another layout of the same sizes: a new batch
                pass
        batch = Batch(m0, len(models), nthread=1)
        if shared is None:
            batch.set_models(list(models))
            names = frozenset()
        else:
            names = set_case_fields(batch, m0, shared.fields)
        self._batches[key] = (sig, batch, m0, names)
        return batch

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None
        for _, b, _, _ in self._batches.values():
            b.set_models(None)  # the batch no longer keeps the case models alive
        self._batches = {}

    def __enter__(self) -> "Lanes":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass(frozen=True)
class SharedModel:
    """Case models as one base model and each case's fields: ``fields[k]`` is ({MjModel field or
    "opt.<name>": value}, whether ``mj_setConst`` must follow), what the engine's case models change
    (``kneedesign.sim.engine`` builds them)."""

    base: mujoco.MjModel
    fields: tuple


_MASS_FIELDS = frozenset({"body_mass", "body_inertia"})
"""Case fields whose change needs ``mj_setConst`` (the derived masses and inertias)."""


def set_case_fields(batch, base: mujoco.MjModel, fields: Sequence[tuple[dict, bool]],
                    expanded: frozenset = frozenset()) -> frozenset:
    """Give each simulation k of ``batch`` (a ``mujoco.batch.Batch`` of ``base``) the fields ``fields[k]``
    (the others keep ``base``'s), then recompute the derived constants where a case changes masses: the
    physics of a copy of ``base`` with those fields set and ``mj_setConst`` run, bit for bit. A reused
    batch passes the names it ``expanded`` before: they are reset to ``base``'s value where no case sets
    them, and with masses among them every simulation's constants are recomputed (a previous case's
    masses must not linger). Returns the names now expanded."""
    names = frozenset(k for f, _ in fields for k in f) | expanded
    for name in sorted(names):
        rows = batch.expand(name)
        default = getattr(base.opt, name[4:]) if name.startswith("opt.") else getattr(base, name)
        for k, (f, _) in enumerate(fields):
            rows[k] = f.get(name, default)
    ids = [k for k, (_, c) in enumerate(fields) if c or not expanded.isdisjoint(_MASS_FIELDS)]
    if ids:
        batch.set_const(ids)
    return names


@dataclass(frozen=True)
class RobotIO:
    """Where a compiled model keeps what a controller reads and sets.

    Attributes:
        nq, nv: sizes (state layout: time, qpos, qvel, ...).
        qpos_adr, qvel_adr: free joint addresses (position 3 + quaternion 4; linear velocity in the
            world frame 3 + angular velocity in the body frame 3).
        joint_names: the J actuated joints, MJCF order.
        joint_qpos_adr, joint_dof_adr: (J,) their addresses.
        joint_actuator: (J,) the actuator driving each joint.
        servo_kp_nm_rad: (J,) position gain of that actuator (NaN if it is not an affine position servo).
        sensors: the engine's sensor layout.
        limb_found, limb_force_adr, limb_present: sensor addresses of the 4 feet then the 4 knee wheels,
            precomputed for :func:`observe` ((8,) "found" entries, (8, 3) net contact force, (8,) bool
            whether the model has that limb's sensor).
    """

    nq: int
    nv: int
    qpos_adr: int
    qvel_adr: int
    joint_names: tuple[str, ...]
    joint_qpos_adr: np.ndarray
    joint_dof_adr: np.ndarray
    joint_actuator: np.ndarray
    servo_kp_nm_rad: np.ndarray
    sensors: SensorLayout
    limb_found: np.ndarray | None = None
    limb_force_adr: np.ndarray | None = None
    limb_present: np.ndarray | None = None


def robot_io(model: mujoco.MjModel, free_joint: int, sensors: SensorLayout) -> RobotIO:
    """The :class:`RobotIO` of ``model`` (``free_joint``: the robot's free joint id)."""
    joints: dict[int, int] = {}
    for a in range(model.nu):
        if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT:
            joints.setdefault(int(model.actuator_trnid[a, 0]), a)
    order = sorted(joints, key=lambda j: model.jnt_qposadr[j])
    act = np.array([joints[j] for j in order], int)
    kp = np.full(len(order), np.nan)
    for k, a in enumerate(act):
        servo = (model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE
                 and model.actuator_gainprm[a, 0] > 0.0
                 and np.isclose(model.actuator_biasprm[a, 1], -model.actuator_gainprm[a, 0]))
        if servo:
            kp[k] = model.actuator_gainprm[a, 0]
    return RobotIO(nq=model.nq, nv=model.nv, qpos_adr=int(model.jnt_qposadr[free_joint]),
                   qvel_adr=int(model.jnt_dofadr[free_joint]),
                   joint_names=tuple(mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) for j in order),
                   joint_qpos_adr=np.array([model.jnt_qposadr[j] for j in order], int),
                   joint_dof_adr=np.array([model.jnt_dofadr[j] for j in order], int),
                   joint_actuator=act, servo_kp_nm_rad=kp, sensors=sensors, **dict(zip(
                       ("limb_found", "limb_force_adr", "limb_present"), _limb_index(sensors))))


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices of (..., 4) quaternions w, x, y, z (normalised here)."""
    q = np.asarray(q, float)
    q = q / np.sqrt((q * q).sum(axis=-1, keepdims=True))
    w, x, y, z = (q[..., i] for i in range(4))
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def _limb_index(sensors: SensorLayout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(8,) "found" addresses of the 4 feet then the 4 knees, (8, 3) their net-force addresses, (8,) present."""
    found = np.concatenate([sensors.foot_adr, sensors.knee_adr])
    present = found >= 0
    safe = np.where(present, found, 0)
    return safe, safe[:, None] + np.arange(1, 4)[None, :], present


_QUAT_MAT = np.zeros((16, 9))
"""Maps the outer product q q^T (flattened, w x y z) of a quaternion to |q|^2 R (row-major): R is a
quadratic form of q, so one matrix product gives a batch of rotation matrices."""
for _r, _terms in enumerate((((0, 0, 1), (1, 1, 1), (2, 2, -1), (3, 3, -1)), ((1, 2, 2), (0, 3, -2)),
                             ((1, 3, 2), (0, 2, 2)), ((1, 2, 2), (0, 3, 2)),
                             ((0, 0, 1), (1, 1, -1), (2, 2, 1), (3, 3, -1)), ((2, 3, 2), (0, 1, -2)),
                             ((1, 3, 2), (0, 2, -2)), ((2, 3, 2), (0, 1, 2)),
                             ((0, 0, 1), (1, 1, -1), (2, 2, -1), (3, 3, 1)))):
    for _i, _j, _c in _terms:
        _QUAT_MAT[4 * _i + _j, _r] += _c
del _r, _terms, _i, _j, _c


def _rotations(q: np.ndarray) -> np.ndarray:
    """(B, 3, 3) rotation matrices of (B, 4) quaternions w, x, y, z (any norm): :func:`quat_to_mat` to
    rounding, in a few numpy calls (the observation is built every control period).

    The product is an ``einsum``, not ``@``: BLAS's matrix product rounds a row differently with the
    number of rows (OpenBLAS, 58 of the batch sizes 1-256 gave other bits than row by row), so a robot's
    observation, and on a chaotic 40 deg slope its whole run, depended on how many robots shared its
    lane. ``einsum`` gives every row the bits it has alone."""
    outer = (q[:, :, None] * q[:, None, :]).reshape(len(q), 16)
    return (np.einsum("bk,kr->br", outer, _QUAT_MAT)
            / (outer[:, [0, 5, 10, 15]].sum(axis=1, keepdims=True))).reshape(len(q), 3, 3)


_ROTATED = frozenset({"base_lin_vel_b_m_s", "projected_gravity_b", "base_ang_vel_w_rad_s"})
_CONTACTS = frozenset({"foot_contact", "knee_contact", "foot_force_n", "knee_force_n"})


def observe(io: RobotIO, states: np.ndarray, sensor_rows: np.ndarray | None, gravity_unit: np.ndarray,
            command: np.ndarray, last_targets: np.ndarray, ground,
            fields: frozenset[str] | None = None) -> Observation:
    """The :class:`Observation` of B full-physics states ((B, nstate)) and their latest sensor rows
    ((B, nsensordata), None before the first step: no contacts). ``gravity_unit`` (B, 3) world;
    ``ground``: the :mod:`kneedesign.sim.terrain` ground (its normal at the contacts gives the normal
    forces), or a (3,) world normal.

    Built with few numpy calls (it runs once per control period and lane): one private copy of the
    states that the fields view, index arrays precomputed in ``io``. ``fields``: the Observation
    fields to build (a controller's ``observes``); the others are None. None: all of them."""
    st = np.array(states, float)  # private copy: the fields below are views of it
    b_count = len(st)
    nq = io.nq
    a, v = 1 + io.qpos_adr, 1 + nq + io.qvel_adr
    quat = st[:, a + 3:a + 7]
    lin_w = st[:, v:v + 3]
    ang_b = st[:, v + 3:v + 6]
    want = (lambda name: True) if fields is None else fields.__contains__
    in_base = ang_w = touch = force = None
    if fields is None or not _ROTATED.isdisjoint(fields):
        rot = _rotations(quat)  # world <- base
        # base-frame linear velocity and gravity in one product (R^T x), world angular velocity (R x)
        in_base = np.einsum("bji,bkj->bki", rot, np.stack([lin_w, gravity_unit], axis=1))
        ang_w = np.einsum("bij,bj->bi", rot, ang_b) if want("base_ang_vel_w_rad_s") else None
    if fields is not None and _CONTACTS.isdisjoint(fields):
        pass
    elif sensor_rows is not None and io.sensors.traced:
        found, force_adr, present = io.limb_found, io.limb_force_adr, io.limb_present
        if found is None:
            found, force_adr, present = _limb_index(io.sensors)
        touch = (sensor_rows[:, found] > 0) & present
        if want("foot_force_n") or want("knee_force_n"):
            if isinstance(ground, np.ndarray):
                normal = ground
            elif hasattr(ground, "n"):  # a plane
                normal = ground.n
            else:
                normal = ground.normal_at(sensor_rows[:, force_adr + 3])  # at the contact centroids
            # the ground's force on the body is minus the sensor's net force; its component along the normal
            force = np.where(present, -(sensor_rows[:, force_adr] * normal).sum(axis=-1), 0.0)
    else:
        touch = np.zeros((b_count, 8), bool)
        force = np.zeros((b_count, 8))
    out = dict(
        time_s=st[:, 0], base_pos_m=st[:, a:a + 3], base_quat_wxyz=quat,
        base_lin_vel_w_m_s=lin_w, base_ang_vel_w_rad_s=ang_w,
        base_lin_vel_b_m_s=None if in_base is None else in_base[:, 0], base_ang_vel_b_rad_s=ang_b,
        projected_gravity_b=None if in_base is None else in_base[:, 1],
        joint_pos_rad=st[:, 1 + io.joint_qpos_adr] if want("joint_pos_rad") else None,
        joint_vel_rad_s=st[:, 1 + nq + io.joint_dof_adr] if want("joint_vel_rad_s") else None,
        foot_contact=None if touch is None else touch[:, :4], knee_contact=None if touch is None else touch[:, 4:],
        foot_force_n=None if force is None else force[:, :4], knee_force_n=None if force is None else force[:, 4:],
        command=np.array(command, float) if want("command") else None,
        last_targets_rad=np.array(last_targets, float) if want("last_targets_rad") else None)
    if fields is not None:  # the undeclared fields are None
        out = {k: (v if k == "time_s" or k in fields else None) for k, v in out.items()}
    return Observation(**out, joint_names=io.joint_names)


def split_action(action, b_count: int, n_joints: int) -> tuple[np.ndarray, np.ndarray | None]:
    """(targets, torque_ff or None) of a controller's return value, checked for shape and finiteness."""
    ff = None
    if isinstance(action, tuple):
        if len(action) != 2:
            raise ParameterError("a controller returns targets or (targets, torque_ff_nm)")
        action, ff = action
        ff = np.asarray(ff, float)
    targets = np.asarray(action, float)
    for name, arr in (("targets", targets), ("torque_ff_nm", ff)):
        if arr is None:
            continue
        if arr.shape != (b_count, n_joints):
            raise ParameterError(f"controller {name}: shape {arr.shape}, expected ({b_count}, {n_joints})")
        if not np.all(np.isfinite(arr)):
            raise ParameterError(f"controller {name}: non-finite values")
    return targets, ff


@dataclass
class ClosedLoopRecord:
    """What a closed-loop batch recorded (the open-loop rollout's arrays plus the controls).

    Attributes:
        states: (B, nstep, nstate) full physics state after each step.
        sensordata: (B, nstep, nsensordata) sensor row of each step (computed at its start).
        ctrl: (B, nstep, nu) actuator controls of each step.
        controller_s: wall time spent in the controller's calls [s], summed over the lanes.
        observe_s: wall time spent building observations [s], summed over the lanes.
        step_s: wall time spent stepping [s] (the native batch calls), summed over the lanes.
        copy_s: wall time spent setting controls and copying states and sensor rows into the record [s],
            summed over the lanes.
        lane_s: the lanes' wall time from start to end [s], summed (the rest of it is the loop's other
            Python and waiting for the GIL).
    """

    states: np.ndarray
    sensordata: np.ndarray
    ctrl: np.ndarray
    controller_s: float
    observe_s: float
    step_s: float
    copy_s: float = 0.0
    lane_s: float = 0.0


def run_closed_loop(lanes: Lanes, models: Sequence[mujoco.MjModel], initial_states: np.ndarray, ctrl0: np.ndarray,
                    xfrc: np.ndarray | None, nstep: int, period: int, controller: Controller, cases: Sequence,
                    io: RobotIO, gravity_unit: np.ndarray, command: np.ndarray, ground,
                    shared: SharedModel | None = None, sensor_stride: int = 1,
                    records: dict | None = None, history: bool = True) -> ClosedLoopRecord:
    """Step B cases ``nstep`` steps under ``controller``, called every ``period`` steps (see module doc).

    With several lanes the batch is dealt round-robin into one sub-batch per lane, and each lane runs
    its own loop (stepping, observation, its own copy of the controller, ``copy.deepcopy``) with no
    barrier between lanes: on a loaded machine a lock-step barrier every period waits for the slowest
    thread 50 times a simulated second (measured: ratio to raw rollout 0.58-1.14 in lock step).

    Args:
        lanes: the stepping lanes.
        models: B case models (same sizes).
        initial_states: (B, nstate) full physics states at t = 0.
        ctrl0: (B, nu) controls before the controller's first call (actuators it does not drive keep them).
        xfrc: (B, nstep, nbody, 6) applied forces per step, or None.
        nstep: steps to record.
        period: steps per control period.
        controller: called once per period for each lane's sub-batch.
        cases: the B cases (passed to ``controller.reset``).
        io: the model's :class:`RobotIO`.
        gravity_unit, command: (B, nperiod, 3) unit gravity (world) and command at each period's start.
        ground: the model's ground (:mod:`kneedesign.sim.ground`) or a (3,) world normal, for the
            contacts' normal forces.
        shared: the case models as one base model and B cases' fields: the lanes step that (see
            :meth:`Lanes.batch`), the same physics with less memory traffic; ``models`` still serve the
            controller. None: the lanes step ``models``.
        sensor_stride: record the sensor rows j = 0, k, 2k, ... only (k = ``sensor_stride``; the others of
            ``rec.sensordata`` are left unwritten, their contents undefined), what the engine's scoring reads
            at its sample stride. A sensor row is 10 times a state's size (396 against 38 values on the paper
            design): writing every one was most of the record's memory traffic.
        records: memory for ``states`` and ``sensordata``, reused from one call to the next (an empty
            dict the caller keeps and passes again, from one thread at a time; the next call overwrites
            them); None allocates anew. ``ctrl`` is always new.
        history: False leaves the sensors' history (``mjSTATE_HISTORY``) out of ``states``, as the engine's
            held records do (its scoring reads time, qpos and qvel): with the sensors computed at the sample
            rate only (``load_model(sample_hz=...)``) it is most of a state row (499 of 537 values on the
            paper design's traced model), which the lanes otherwise record and copy every step.
    """
    b_count = len(models)
    m0 = models[0]
    spec = record_spec(history)
    nstate = mujoco.mj_stateSize(m0, spec)
    if sensor_stride < 1:
        raise ParameterError(f"sensor_stride={sensor_stride}: valid range >= 1")
    key = ("closed loop", b_count, nstep, nstate, m0.nsensordata)
    memory = None if records is None else records.get(key)
    if memory is None:
        memory = (np.empty((b_count, nstep, nstate)), np.empty((b_count, nstep, m0.nsensordata)))
        if records is not None:  # keep one set of arrays: the next batch has the same shapes
            records.clear()
            records[key] = memory
    rec = ClosedLoopRecord(states=memory[0], sensordata=memory[1], ctrl=np.empty((b_count, nstep, m0.nu)),
                           controller_s=0.0, observe_s=0.0, step_s=0.0)
    n_lanes = min(lanes.nthread, b_count)
    subsets = [slice(k, b_count, n_lanes) for k in range(n_lanes)]  # basic slices: the lanes' rows are views
    controllers = [controller] + [copy.deepcopy(controller) for _ in range(n_lanes - 1)]
    args = (models, initial_states, ctrl0, xfrc, nstep, period, cases, io, gravity_unit, command, ground, rec, shared,
            int(sensor_stride), spec)
    if n_lanes == 1:
        _run_lane(lanes, 0, subsets[0], controllers[0], *args)
    else:
        lanes.map(lambda _, k: _run_lane(lanes, k, subsets[k], controllers[k], *args), n_lanes)
    return rec


def _run_lane(lanes: Lanes, lane: int, idx: slice, controller: Controller, models, initial_states, ctrl0,
              xfrc, nstep: int, period: int, cases, io: RobotIO, gravity_unit, command, ground,
              rec: ClosedLoopRecord, shared: SharedModel | None, sensor_stride: int, full: int) -> None:
    """The closed loop of the cases ``idx`` (one lane): writes their rows of ``rec`` (states of the record spec
    ``full``, :func:`record_spec`)."""
    ids = range(len(models))[idx]
    b_count = len(ids)
    spec = int(mujoco.mjtState.mjSTATE_CTRL | mujoco.mjtState.mjSTATE_XFRC_APPLIED)
    states, sensordata, ctrl_log = rec.states, rec.sensordata, rec.ctrl
    t_lane = t = time.perf_counter()
    batch = lanes.batch(lane, [models[i] for i in ids],
                        None if shared is None else SharedModel(shared.base, tuple(shared.fields[i] for i in ids)))
    rows_ctrl = batch.bind("ctrl")  # live views of the simulations' state rows
    ctrl = np.array(ctrl0[idx], float)
    _load_rows(batch, models[ids[0]], initial_states[idx], ctrl)
    current = without_history(models[ids[0]], np.array(initial_states[idx], float), full)  # the record's layout
    act = io.joint_actuator
    kp = io.servo_kp_nm_rad
    targets = ctrl[:, act].copy()
    grav, cmd = gravity_unit[idx], command[idx]
    frozen = np.zeros(b_count, bool)
    latest = np.empty((b_count, sensordata.shape[2]))  # each case's last sensor row (what observe reads)
    warn0 = batch.warning[:, :, 1].copy()
    buffers: dict[int, dict] = {}  # per chunk length: the C-contiguous arrays one call records into
    t_ctrl = t_step = t_copy = 0.0
    obs = observe(io, current, None, grav[:, 0], cmd[:, 0], targets, ground)
    bind_all, bind = getattr(controller, "bind_models", None), getattr(controller, "bind_model", None)
    if bind_all is not None:  # a controller that needs the robot (a gait's legs, each case's mass) gets the lane's
        bind_all([models[i] for i in ids])  # case models
    elif bind is not None:  # or the lane's first case model
        bind(models[ids[0]])
    controller.reset(obs, [cases[i] for i in ids])
    fields = getattr(controller, "observes", None)  # the fields it reads (None: all); reset saw them all
    fields = None if fields is None else frozenset(fields)
    t_obs = time.perf_counter() - t
    k0 = chunk = 0
    while k0 < nstep:
        k1 = min(nstep, k0 + period)
        n = k1 - k0
        t = time.perf_counter()
        targets, ff = split_action(controller(obs), b_count, len(act))
        t_ctrl += time.perf_counter() - t
        t = time.perf_counter()
        ctrl[:, act] = targets
        if ff is not None:
            if np.any(np.isnan(kp)):
                raise ParameterError("feed-forward torque needs affine position servos on every actuated joint")
            ctrl[:, act] += ff / kp[None, :]
        ctrl_log[idx, k0:k1] = ctrl[:, None, :]
        out = buffers.get(n)
        if out is None:
            out = buffers[n] = {full: np.empty((b_count, n, states.shape[2])),
                                "sensordata": np.empty((b_count, n, sensordata.shape[2]))}
        live = None if not frozen.any() else np.flatnonzero(~frozen)
        control = None
        if xfrc is None:  # the targets held over the period (zero-order hold): the rows' ctrl
            rows_ctrl[:] = ctrl
        else:
            control = np.concatenate([np.broadcast_to(ctrl[:, None, :], (b_count, n, ctrl.shape[1])),
                                      xfrc[idx, k0:k1].reshape(b_count, n, -1)], axis=2)
            control = control if live is None else control[live]
        t_native = time.perf_counter()
        _step(batch, n, control, spec if xfrc is not None else 0, live, out, full)
        t_native = time.perf_counter() - t_native
        st, sd = out[full], out["sensordata"]
        r0 = -(-k0 // sensor_stride) * sensor_stride  # the first recorded sensor row of this period
        keep = slice(r0 - k0, None, sensor_stride)
        if live is None:
            states[idx, k0:k1] = st
            sensordata[idx, r0:k1:sensor_stride] = sd[:, keep]
            current[:] = st[:, -1]
            latest[:] = sd[:, -1]
        else:  # as rollout does after a warning: a frozen case repeats its last state and sensor row
            for j, i in enumerate(ids):
                if frozen[j]:
                    states[i, k0:k1] = current[j]
                    sensordata[i, r0:k1:sensor_stride] = latest[j]
            live_ids = np.asarray(ids)[live]
            states[live_ids, k0:k1] = st[:len(live)]
            sensordata[live_ids, r0:k1:sensor_stride] = sd[:len(live), keep]
            current[live] = st[:len(live), -1]
            latest[live] = sd[:len(live), -1]
        warn = batch.warning[:, :, 1]
        frozen |= (warn > warn0).any(axis=1)  # a case that raised a warning stays frozen, as in one rollout
        t_step += t_native
        t_copy += time.perf_counter() - t - t_native
        k0 = k1
        chunk += 1
        if k0 < nstep:
            t = time.perf_counter()
            c = min(chunk, grav.shape[1] - 1)
            obs = observe(io, current, latest, grav[:, c], cmd[:, c], targets, ground, fields)
            t_obs += time.perf_counter() - t
    with _STATS_LOCK:  # summed over the lanes
        rec.controller_s += t_ctrl
        rec.observe_s += t_obs
        rec.step_s += t_step
        rec.copy_s += t_copy
        rec.lane_s += time.perf_counter() - t_lane


def record_spec(history: bool = True) -> int:
    """The mjtState spec of recorded states: full physics, without the sensors' history unless ``history``."""
    full = int(mujoco.mjtState.mjSTATE_FULLPHYSICS)
    return full if history else full & ~int(mujoco.mjtState.mjSTATE_HISTORY)


def without_history(model: mujoco.MjModel, states: np.ndarray, spec: int | None = None) -> np.ndarray:
    """Full-physics state rows (..., nstate) in the layout of the record spec ``spec`` (default: without the
    sensors' history, :func:`record_spec`): the history's columns dropped when the spec leaves it out."""
    spec = record_spec(False) if spec is None else spec
    if not model.nhistory or spec & int(mujoco.mjtState.mjSTATE_HISTORY):
        return states
    start = 1 + model.nq + model.nv + model.na  # time, qpos, qvel, act, then the history
    return np.concatenate([states[..., :start], states[..., start + model.nhistory:]], axis=-1)


def _load_rows(batch, model: mujoco.MjModel, states: np.ndarray, ctrl: np.ndarray) -> None:
    """Set the batch's state rows to the full physics ``states`` with ``ctrl``, zero warmstart and no applied
    forces: the start of an open-loop rollout (``initial_warmstart`` zero)."""
    data = mujoco.MjData(model)
    full, integration = mujoco.mjtState.mjSTATE_FULLPHYSICS, mujoco.mjtState.mjSTATE_INTEGRATION
    for k in range(len(states)):
        mujoco.mj_resetData(model, data)
        mujoco.mj_setState(model, data, states[k], full)
        data.ctrl[:] = ctrl[k]
        mujoco.mj_getState(model, data, batch.state[k], integration)


def _step(batch, n: int, control, spec: int, live, out: dict, full: int) -> None:
    """One control period of ``n`` steps of the simulations ``live`` (None: all), recorded into ``out`` (states
    of the record spec ``full``)."""
    if live is not None:  # fewer simulations than the buffers hold: record into views of their first rows
        k = len(live)
        got = batch.rollout(n, control, control_spec=spec or mujoco.mjtState.mjSTATE_CTRL.value,
                            record=(full, "sensordata"), ids=live)
        out[full][:k], out["sensordata"][:k] = got[full], got["sensordata"]
        return
    batch.rollout(n, control, control_spec=spec or mujoco.mjtState.mjSTATE_CTRL.value,
                  record=(full, "sensordata"), out=out)


def joint_torques(model: mujoco.MjModel, io: RobotIO, qpos: np.ndarray, qvel: np.ndarray,
                  ctrl: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """((K, J) actuator torque on each actuated joint [N m], (J,) its limit) at K states and controls,
    as MuJoCo's forward pass computes it for affine actuators without dynamics (position servos):
    ``clip(gain ctrl + b0 + b1 gear q + b2 gear qdot, forcerange) * gear``, then the joint's
    ``actuatorfrcrange``. None when an actuator is of another kind."""
    a = io.joint_actuator
    fixed = model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED
    affine = np.isin(model.actuator_biastype[a], [mujoco.mjtBias.mjBIAS_AFFINE, mujoco.mjtBias.mjBIAS_NONE])
    nodyn = model.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
    if not (fixed.all() and affine.all() and nodyn.all()):
        return None
    gear = model.actuator_gear[a, 0]
    q = qpos[:, io.joint_qpos_adr] * gear
    qd = qvel[:, io.joint_dof_adr] * gear
    bias = np.where(model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE, 1.0, 0.0)
    b = model.actuator_biasprm[a]
    force = model.actuator_gainprm[a, 0] * ctrl[:, a] + bias * (b[:, 0] + b[:, 1] * q + b[:, 2] * qd)
    lo = np.where(model.actuator_forcelimited[a] == 1, model.actuator_forcerange[a, 0], -np.inf)
    hi = np.where(model.actuator_forcelimited[a] == 1, model.actuator_forcerange[a, 1], np.inf)
    tau = np.clip(force, lo, hi) * gear
    joints = model.actuator_trnid[a, 0]
    jlim = model.jnt_actfrclimited[joints] == 1
    jlo = np.where(jlim, model.jnt_actfrcrange[joints, 0], -np.inf)
    jhi = np.where(jlim, model.jnt_actfrcrange[joints, 1], np.inf)
    tau = np.clip(tau, jlo, jhi)
    limit = np.minimum(np.maximum(np.abs(lo), np.abs(hi)) * np.abs(gear), np.maximum(np.abs(jlo), np.abs(jhi)))
    return tau, limit

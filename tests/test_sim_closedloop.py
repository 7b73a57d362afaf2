"""Closed-loop engine: hold reproduces the open-loop engine bit for bit, a servo follows a sinusoid
with its analytic lag, feed-forward torque, observation frames, batching and the controller registry."""

import math

import mujoco
import numpy as np
import pytest

from kneedesign.errors import ParameterError
from kneedesign.sim.closedloop import observe, quat_to_mat, robot_io
from kneedesign.sim.contacts import sensor_layout
from kneedesign.sim.control import (CONTROLLERS, HoldController, SineController, make_controller,
                                    register_controller)
from kneedesign.sim.engine import Case, Posture, Push, load_model, run_cases
from kneedesign.sim.postures import load_postures
from kneedesign.sim.tilt import tilt_case

# A heavy base resting on the floor carrying one arm on a vertical hinge (gravity does not act on
# it), driven by a position servo: theta / theta_ref = KP / (I s^2 + KV s + KP).
I_ARM, KP, KV = 0.01, 10.0, 0.2
SERVO_XML = f"""<mujoco><option timestep="0.001"/><worldbody><geom name="floor" type="plane" size="5 5 .1"/>
<body name="base" pos="0 0 0.1"><freejoint/><geom type="box" size=".3 .3 .1" mass="1000"/>
<body name="arm" pos="0 0 0.15"><joint name="yaw" axis="0 0 1"/>
<geom type="box" size=".1 .01 .01" mass="1e-6" contype="0" conaffinity="0"/>
<inertial pos="0 0 0" mass="1" diaginertia="{I_ARM} {I_ARM} {I_ARM}"/></body></body></worldbody>
<actuator><position name="yaw" joint="yaw" kp="{KP}" kv="{KV}" forcerange="-80 80"/></actuator></mujoco>"""
ZERO = Posture.from_dict("zero", {"yaw": 0.0}, 0.1)


def servo_spec():
    return mujoco.MjSpec.from_string(SERVO_XML)


@pytest.fixture(scope="module")
def robot(paper_build):
    scene = paper_build.out_dir / "mjcf" / "scene.xml"
    return scene, load_postures(paper_build.out_dir, load_model(scene))


def test_hold_controller_reproduces_the_open_loop_engine_bit_for_bit(robot):
    scene, postures = robot
    cases = [Case(name="crawl", posture=postures["crawl"], slope_rad=0.3, hold_kp_nm_rad=2000.0),
             Case(name="push", posture=postures["stand"], slope_rad=0.2, heading_rad=1.0,
                  push=Push((40.0, 0.0, 0.0), 0.4, 0.2), joint_noise_rad=(("LF_HFE", 0.02),)),
             tilt_case(Case(name="tilt", posture=postures["stand"], friction=0.5), rate_rad_s=math.radians(30.0),
                       max_slope_rad=math.radians(40.0))]
    open_loop = run_cases(scene, cases, duration_s=1.5, keep_trace=True)
    closed = run_cases(scene, cases, duration_s=1.5, keep_trace=True, controller=HoldController(control_hz=50.0))
    for a, b in zip(open_loop, closed):
        assert a.status == "ok" and a.metrics() == b.metrics(), a.case.name
        np.testing.assert_array_equal(a.trace.qpos, b.trace.qpos)  # the states, not only the metrics
    assert open_loop[2].failure_mode == "slide"  # the tilt case exercised the xfrc path up to a failure


def test_a_servo_follows_a_sinusoid_with_its_analytic_lag():
    amp, f_hz, period_s = 0.1, 1.0, 0.02
    (r,) = run_cases(servo_spec(), [Case(name="sine", posture=ZERO, settle_s=0.0)], sample_hz=1000.0, duration_s=5.0,
                     keep_trace=True, controller=SineController(amp, f_hz, control_hz=1.0 / period_s))
    assert r.status == "ok"
    t, q = r.trace.t_s, r.trace.qpos[:, 7]
    sel = t > 2.0  # transient (time constant 1 / (zeta wn) = 0.1 s) gone
    w = 2.0 * math.pi * f_hz
    basis = np.stack([np.sin(w * t[sel]), np.cos(w * t[sel]), np.ones(sel.sum())], axis=1)
    a, b, _ = np.linalg.lstsq(basis, q[sel], rcond=None)[0]
    h = KP / complex(KP - I_ARM * w * w, KV * w)
    # Zero-order hold of the targets over one control period: gain sinc(w T / 2), delay T / 2.
    expect_gain = abs(h) * math.sin(w * period_s / 2) / (w * period_s / 2)
    expect_lag = -np.angle(h) + w * period_s / 2
    assert math.hypot(a, b) / amp == pytest.approx(expect_gain, rel=2e-3)
    # semi-implicit Euler adds about half a physics step of delay: allow one step (w dt = 0.36 deg)
    assert -math.atan2(b, a) == pytest.approx(expect_lag, abs=w * 1e-3)


class FeedForward:
    control_hz = 50.0

    def __init__(self, torque_nm):
        self.torque_nm = torque_nm

    def reset(self, obs, cases):
        self.b = obs.batch_size

    def __call__(self, obs):
        return np.zeros((self.b, 1)), np.full((self.b, 1), self.torque_nm)


def test_feed_forward_torque_adds_to_the_servo_and_stays_inside_its_limit():
    cases = [Case(name="ff", posture=ZERO, settle_s=0.0)]
    (r,) = run_cases(servo_spec(), cases, duration_s=2.0, keep_trace=True, controller=FeedForward(1.0))
    assert r.trace.qpos[-1, 7] == pytest.approx(1.0 / KP, rel=1e-3)  # kp (0 - q) + tau = 0
    (r,) = run_cases(servo_spec(), cases, sample_hz=1000.0, duration_s=0.04, keep_trace=True,
                     controller=FeedForward(500.0))
    # clamped at 80 N m: the arm accelerates at 80 / I, never at 500 / I (the servo's own kp q and kv
    # qdot stay below 420 N m in the first 20 ms)
    assert r.status == "ok", r.reason
    t, q = r.trace.t_s, r.trace.qpos[:, 7]
    early = (t > 0.002) & (t < 0.02)
    accel = np.polyfit(t[early], q[early], 2)[0] * 2.0
    assert accel == pytest.approx(80.0 / I_ARM, rel=0.05)
    assert r.torque_sat_frac == 1.0 and np.all(r.trace.joint_torque_nm == 80.0)


def test_same_case_alone_in_a_batch_and_twice_gives_identical_metrics(robot):
    scene, postures = robot
    target = Case(name="t", posture=postures["crawl"], slope_rad=0.2, friction=0.7, hold_kp_nm_rad=2000.0)
    others = [Case(name="o1", posture=postures["stand"], slope_rad=0.1), Case(name="o2", posture=postures["crouch"])]
    ctl = SineController(0.05, 1.5)
    (alone,) = run_cases(scene, [target], duration_s=1.0, nthread=1, controller=ctl)
    batch = run_cases(scene, [others[0], target, others[1]], duration_s=1.0, nthread=2, controller=ctl)
    again = run_cases(scene, [others[0], target, others[1]], duration_s=1.0, nthread=2, controller=ctl)
    assert alone.status == "ok" and batch[1].metrics() == alone.metrics()
    assert [r.metrics() for r in batch] == [r.metrics() for r in again]
    assert batch[0].metrics() != alone.metrics()


def test_observation_frames_and_signs():
    # A base yawed +90 deg (x forward now along world +y), moving along world +x at 1 m/s and yawing
    # at 0.5 rad/s, on a floor whose gravity is rotated by 30 deg about world y.
    m = load_model(servo_spec())
    d = mujoco.MjData(m)
    half = math.radians(90.0) / 2
    d.qpos[3:7] = [math.cos(half), 0.0, 0.0, math.sin(half)]
    d.qpos[7] = 0.3
    d.qvel[0:3] = [1.0, 0.0, 0.0]  # world frame
    d.qvel[3:6] = [0.0, 0.0, 0.5]  # body frame
    d.qvel[6] = -0.2
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    free = int(np.flatnonzero(m.jnt_type == mujoco.mjtJoint.mjJNT_FREE)[0])
    io = robot_io(m, free, sensor_layout(m))
    a = math.radians(30.0)
    g = np.array([[-math.sin(a), 0.0, -math.cos(a)]])  # uphill +x
    obs = observe(io, state[None], None, g, np.array([[0.5, 0.0, 0.1]]), np.array([[0.0]]), np.array([0, 0, 1.0]))
    assert obs.joint_names == ("yaw",) and obs.joint_pos_rad[0, 0] == 0.3 and obs.joint_vel_rad_s[0, 0] == -0.2
    np.testing.assert_allclose(obs.base_lin_vel_b_m_s[0], [0.0, -1.0, 0.0], atol=1e-12)  # world +x is base -y
    np.testing.assert_allclose(obs.base_ang_vel_w_rad_s[0], [0.0, 0.0, 0.5], atol=1e-12)
    # gravity pulls towards world -x (downhill) and -z: in the base frame -x world is +y base
    np.testing.assert_allclose(obs.projected_gravity_b[0], [0.0, math.sin(a), -math.cos(a)], atol=1e-12)
    np.testing.assert_allclose(quat_to_mat(obs.base_quat_wxyz)[0] @ [1.0, 0, 0], [0.0, 1.0, 0.0], atol=1e-12)
    assert not obs.foot_contact.any() and obs.command[0, 0] == 0.5


def test_controller_registry():
    assert isinstance(make_controller("hold"), HoldController)
    with pytest.raises(ParameterError, match="one of .*hold"):
        make_controller("moonwalk")
    register_controller("test_sine", SineController)
    try:
        assert isinstance(make_controller("test_sine", amplitude_rad=0.2), SineController)
    finally:
        CONTROLLERS.pop("test_sine")


def test_bad_controller_output_is_refused():
    class Wrong(FeedForward):
        def __call__(self, obs):
            return np.zeros((self.b, 3))

    with pytest.raises(ParameterError, match="shape"):
        run_cases(servo_spec(), [Case(name="w", posture=ZERO)], duration_s=0.1, controller=Wrong(0.0))


def _held_against_rollouts(prep, cases, nstep: int, period: int):
    """A held closed loop of ``prep`` on one lane, and each case's own open-loop rollout of its controls
    (fresh MjData): (record, [(states, sensordata) per case])."""
    import mujoco.rollout
    from kneedesign.sim.closedloop import Lanes, run_closed_loop
    g = np.zeros((len(cases), -(-nstep // period), 3))
    g[..., 2] = -1.0
    with Lanes(1) as lanes:
        rec = run_closed_loop(lanes, prep.models, prep.states, prep.ctrls, None, nstep, period, HoldController(), cases,
                              prep.io, g, np.zeros_like(g), np.array([0.0, 0.0, 1.0]))
    own = [mujoco.rollout.rollout(m, mujoco.MjData(m), prep.states[i:i + 1], rec.ctrl[i:i + 1], nstep=nstep,
                                  initial_warmstart=np.zeros((1, m.nv))) for i, m in enumerate(prep.models)]
    return rec, [(st[0], sd[0]) for st, sd in own]


def test_the_closed_loop_leaves_its_inputs_alone_and_one_lane_data_changes_no_bit(robot):
    """The lanes step their cases on one reused MjData and write their own copies of the state: the caller's
    initial states and controls are not touched, and the states equal a per-case rollout's (fresh MjData)."""
    from kneedesign.sim.engine import prepare_cases
    scene, postures = robot
    cases = [Case(name=f"c{i}", posture=postures["stand" if i % 2 else "crawl"], slope_rad=0.1 * i) for i in range(3)]
    prep = prepare_cases(scene, cases, trace=True)
    states0, ctrls0 = prep.states.copy(), prep.ctrls.copy()
    rec, own = _held_against_rollouts(prep, cases, 60, 10)
    np.testing.assert_array_equal(prep.states, states0)
    np.testing.assert_array_equal(prep.ctrls, ctrls0)
    for i, (st, _) in enumerate(own):  # one open-loop rollout per case on its own MjData
        np.testing.assert_array_equal(st, rec.states[i])


def test_records_without_the_sensors_history_are_the_full_rows_less_its_columns(robot):
    """run_closed_loop(history=False), as the engine runs closed loops on a model whose sensors are sampled: the
    states are the full-physics records with the history's columns dropped, bit for bit, on narrower rows;
    the recorded sensor rows and the controls are the same."""
    from kneedesign.sim.closedloop import Lanes, run_closed_loop, without_history
    from kneedesign.sim.engine import prepare_cases
    scene, postures = robot
    model = load_model(scene, trace=True, sample_hz=50.0)
    assert model.nhistory > 0
    cases = [Case(name=f"c{i}", posture=postures["stand" if i % 2 else "crawl"], slope_rad=0.1 * i) for i in range(3)]
    prep = prepare_cases(model, cases, trace=True)
    g = np.zeros((len(cases), 6, 3))
    g[..., 2] = -1.0
    recs = {}
    for history in (True, False):
        with Lanes(2) as lanes:
            recs[history] = run_closed_loop(lanes, prep.models, prep.states, prep.ctrls, None, 60, 10, HoldController(),
                                            cases, prep.io, g, np.zeros_like(g), np.array([0.0, 0.0, 1.0]),
                                            sensor_stride=10, history=history)
    full, short = recs[True], recs[False]
    assert short.states.shape[2] == full.states.shape[2] - model.nhistory
    np.testing.assert_array_equal(short.states, without_history(model, full.states))
    np.testing.assert_array_equal(short.sensordata[:, ::10], full.sensordata[:, ::10])
    np.testing.assert_array_equal(short.ctrl, full.ctrl)


def test_a_controller_that_declares_its_fields_gets_those_and_the_same_run(robot):
    """``observes`` makes the engine build only the declared Observation fields (others None), values
    unchanged: the trot (which declares its six) steps bit-identically with and without the declaration."""
    import dataclasses

    from kneedesign.gaits.controllers import GaitController
    from kneedesign.gaits.trot import TrotController
    from kneedesign.sim.closedloop import Lanes, run_closed_loop
    from kneedesign.sim.engine import prepare_cases
    scene, postures = robot
    cases = [Case(name=f"c{i}", posture=postures["stand"]) for i in range(2)]
    prep = prepare_cases(scene, cases, trace=True)
    nstep, period = 100, 10
    g = np.zeros((2, nstep // period, 3))
    g[..., 2] = -1.0
    cmd = np.zeros_like(g)
    cmd[..., 0] = 0.3

    class Undeclared(TrotController):
        observes = None

    recs = []
    for cls in (TrotController, Undeclared):
        with Lanes(1) as lanes:
            recs.append(run_closed_loop(lanes, prep.models, prep.states, prep.ctrls, None, nstep, period,
                                        GaitController(cls, "trot"), cases, prep.io, g, cmd, np.array([0.0, 0, 1])))
    np.testing.assert_array_equal(recs[0].states, recs[1].states)
    assert np.abs(recs[0].ctrl[:, -1] - recs[0].ctrl[:, 0]).max() > 0.05  # it walked
    args = (prep.io, recs[0].states[:, 50], recs[0].sensordata[:, 50], g[:, 0], cmd[:, 0], recs[0].ctrl[:, 50, :12],
            np.array([0.0, 0.0, 1.0]))
    full, part = observe(*args), observe(*args, fields=TrotController.observes)
    for f in dataclasses.fields(full):
        got = getattr(part, f.name)
        if f.name in TrotController.observes or f.name == "joint_names":
            np.testing.assert_array_equal(got, getattr(full, f.name))
        else:
            assert got is None, f.name


def test_a_diverging_case_freezes_as_in_the_open_loop_and_leaves_its_lane_mates_alone(tmp_path):
    """A stiff servo on a coarse timestep blows up: MuJoCo warns, and the closed loop freezes that case as
    one open-loop rollout does (its records repeat its last ones), while the other cases of its lane step
    on: every case's records equal its own rollout's bit for bit, NaNs included."""
    from kneedesign.sim.engine import prepare_cases
    from test_sim_engine_batch import POSE, XML

    p = tmp_path / "legs.xml"
    p.write_text(XML.format(dt=0.02))
    cases = [Case(name="ok1", posture=POSE, friction=0.9), Case(name="wild", posture=POSE, hold_kp_nm_rad=1e5),
             Case(name="ok2", posture=POSE, slope_rad=0.2)]
    rec, own = _held_against_rollouts(prepare_cases(p, cases, trace=True), cases, 200, 2)
    stuck = []
    for i, (st, sd) in enumerate(own):
        np.testing.assert_array_equal(st, rec.states[i])
        np.testing.assert_array_equal(sd, rec.sensordata[i])
        stuck.append(bool(np.all(st[-1] == st[-2], where=np.isfinite(st[-1]))))
    assert stuck == [False, True, False]  # the wild case was frozen, the others moved to the end


@pytest.mark.parametrize("gait, posture", [("crawl", "crawl"), ("creep", "stand")])
def test_the_crawl_and_creep_declare_what_they_read_and_run_the_same(robot, gait, posture):
    """The crawl and the creep declare their observed fields: the same states bit for bit as with every field."""
    from kneedesign.gaits.controllers import GAITS, GaitController
    from kneedesign.sim.closedloop import Lanes, run_closed_loop
    from kneedesign.sim.engine import prepare_cases
    scene, postures = robot
    cases = [Case(name=f"c{i}", posture=postures[posture], slope_rad=0.1 * i) for i in range(2)]
    prep = prepare_cases(scene, cases, trace=True)
    cls = GAITS[gait]
    hz = GaitController(cls, gait, control_hz=None).control_hz if gait == "creep" else cls.default_control_hz()
    period = max(1, int(round(1.0 / (hz * prep.models[0].opt.timestep))))
    nstep = 100 * period  # the creep holds its pose for its first 0.75 s
    g = np.zeros((2, 100, 3))
    g[..., 2] = -1.0
    cmd = np.zeros_like(g)
    cmd[..., 0] = 0.03
    undeclared = type("Undeclared", (cls,), {"observes": None})
    recs = []
    for c in (cls, undeclared):
        with Lanes(1) as lanes:
            recs.append(run_closed_loop(lanes, prep.models, prep.states, prep.ctrls, None, nstep, period,
                                        GaitController(c, gait, control_hz=hz), cases, prep.io, g, cmd,
                                        np.array([0.0, 0, 1])))
    np.testing.assert_array_equal(recs[0].states, recs[1].states)
    assert cls.observes is not None and np.abs(recs[0].ctrl[:, -1] - recs[0].ctrl[:, 0]).max() > 1e-3  # it moved


def test_recorded_controls_replayed_open_loop_give_the_same_motion(robot):
    """run_cases(controls=...) hands back what a closed loop stepped: a raw mujoco.rollout of the same case
    models replaying those controls reaches the same base positions (the like-for-like raw arm of
    benchmarks/sweep_throughput.py --closed-loop), and a hold's controls are its posture's targets."""
    import mujoco.rollout

    from kneedesign.sim.engine import case_setups

    scene, postures = robot
    cases = [Case(name=f"t{i}", posture=postures["stand"], slope_rad=math.radians(5.0 * i), friction=0.8,
                  command=(0.3, 0.0, 0.0)) for i in range(2)]
    ctl: list = []
    res = run_cases(scene, cases, duration_s=0.6, keep_trace=True, controller=make_controller("trot"),
                    controls=ctl, nthread=1)
    assert len(ctl) == 2 and all(c.shape == (301, 12) for c in ctl)
    assert np.ptp(ctl[0], axis=0).max() > 0.01  # a walking robot's targets move
    model = load_model(scene)
    setups = case_setups(model, cases, 0.6)
    with mujoco.rollout.Rollout(nthread=0) as pool:
        states, _ = pool.rollout([s.model for s in setups], [mujoco.MjData(setups[0].model)],
                                 np.stack([s.state for s in setups]), np.stack(ctl),
                                 control_spec=int(mujoco.mjtState.mjSTATE_CTRL), nstep=setups[0].nstep,
                                 initial_warmstart=np.zeros((2, model.nv)))
    for r, traj in zip(res, states):
        k = int(np.argmin(np.abs(traj[:, 0] - r.trace.t_s[-1])))
        assert traj[k, 0] == pytest.approx(r.trace.t_s[-1], abs=1e-12)
        assert np.abs(traj[k, 1:4] - r.trace.base_pos_m[-1]).max() < 1e-12
    held: list = []
    run_cases(scene, cases[:1], duration_s=0.1, controls=held)
    assert np.array_equal(held[0], np.broadcast_to(held[0][0], held[0].shape))


def test_lanes_stepping_the_shared_base_model_give_the_case_models_physics_bit_for_bit(tmp_path):
    """run_closed_loop(shared=...) steps one copy of the base model with each case's fields (friction,
    gravity, servo gains, base mass with its derived constants) instead of the case models: the records
    are the case models' bit for bit, on two lanes, and again when the lanes' batches are reused for
    other cases (one with a changed mass first, then none: the earlier masses must not linger)."""
    from kneedesign.sim.closedloop import Lanes, run_closed_loop
    from kneedesign.sim.engine import prepare_cases
    from test_sim_engine_batch import POSE, XML, _cases

    p = tmp_path / "legs.xml"
    p.write_text(XML.format(dt=0.002))
    model = load_model(p, trace=True)  # one base model: the second call reuses the lanes' batches
    first = _cases()
    second = [Case(name=f"plain{i}", posture=POSE, friction=0.5 + 0.2 * i) for i in range(4)]
    nstep, period = 120, 10
    g = np.zeros((4, nstep // period, 3))
    g[..., 2] = -1.0
    out = {}
    for shared in (False, True):
        with Lanes(2) as lanes:
            for name, cases in (("first", first), ("second", second)):
                prep = prepare_cases(model, cases, trace=True)
                assert prep.shared.base is model
                rec = run_closed_loop(lanes, prep.models, prep.states, prep.ctrls, None, nstep, period,
                                      SineController(amplitude_rad=0.3, frequency_hz=3.0), cases, prep.io, g, np.zeros_like(g),
                                      np.array([0.0, 0.0, 1.0]), shared=prep.shared if shared else None)
                out[shared, name] = rec
    for name in ("first", "second"):
        np.testing.assert_array_equal(out[False, name].states, out[True, name].states)
        np.testing.assert_array_equal(out[False, name].sensordata, out[True, name].sensordata)
    # the cases differ, so equal records are not a coincidence of identical fields
    assert np.abs(out[False, "first"].states[0, -1] - out[False, "first"].states[1, -1]).max() > 1e-3


def test_sensor_rows_at_a_stride_and_reused_records_change_no_recorded_value(robot):
    """``sensor_stride=k`` records the sensor rows 0, k, 2k, ... (what scoring reads) and the same states:
    the trot observes foot contacts from the last sensor row of each period, which is not a recorded one
    here, and walks the same bit for bit. ``records`` memory reused by a second call gives the same values."""
    from kneedesign.gaits.controllers import GaitController
    from kneedesign.gaits.trot import TrotController
    from kneedesign.sim.closedloop import Lanes, run_closed_loop
    from kneedesign.sim.engine import prepare_cases
    scene, postures = robot
    cases = [Case(name=f"c{i}", posture=postures["stand"], friction=0.6 + 0.3 * i) for i in range(2)]
    prep = prepare_cases(scene, cases, trace=True)
    nstep, period = 501, 10  # 1 s: the feet lift and land
    g = np.zeros((2, -(-nstep // period), 3))
    g[..., 2] = -1.0
    cmd = np.zeros_like(g)
    cmd[..., 0] = 0.3

    class Spy(GaitController):  # keeps the foot contacts it observes
        def __call__(self, obs):
            seen.append(obs.foot_contact.copy())
            return super().__call__(obs)

    runs, records = [], {}
    for stride, memory in ((1, None), (10, records), (10, records)):
        seen: list = []
        with Lanes(1) as lanes:
            rec = run_closed_loop(lanes, prep.models, prep.states, prep.ctrls, None, nstep, period,
                                  Spy(TrotController, "trot"), cases, prep.io, g, cmd,
                                  np.array([0.0, 0.0, 1.0]), shared=prep.shared, sensor_stride=stride, records=memory)
        runs.append((rec.states.copy(), rec.sensordata.copy(), rec.ctrl, np.array(seen[1:])))
    every = runs[0][1]
    # the contacts observed at the start of period c are those of the sensor row before it, c period - 1
    rows = np.arange(1, len(runs[0][3]) + 1) * period - 1
    np.testing.assert_array_equal(runs[0][3], (every[:, rows][..., prep.io.sensors.foot_adr] > 0).transpose(1, 0, 2))
    assert runs[0][3].any() and not runs[0][3].all()  # feet on and off the ground
    for states, sensordata, ctrl, seen in runs[1:]:
        np.testing.assert_array_equal(states, runs[0][0])
        np.testing.assert_array_equal(sensordata[:, ::10], every[:, ::10])
        np.testing.assert_array_equal(ctrl, runs[0][2])
        np.testing.assert_array_equal(seen, runs[0][3])
    assert records


def test_observed_rotations_of_a_robot_do_not_depend_on_how_many_robots_share_its_lane():
    """Every row of the observation's rotation matrices has the bits it has alone, for every batch size
    1-160 (BLAS's matrix product did not: 58 sizes in 1-256 rounded rows differently, and on a 40 deg
    slope the trot's run then depended on its lane mates), and equals quat_to_mat to rounding."""
    from kneedesign.sim.closedloop import _rotations

    q = np.random.default_rng(1).normal(size=(160, 4))
    alone = np.stack([_rotations(q[i:i + 1])[0] for i in range(len(q))])
    for b in range(1, len(q) + 1):
        np.testing.assert_array_equal(_rotations(q[:b]), alone[:b])
    np.testing.assert_allclose(alone, quat_to_mat(q), atol=1e-14)


@pytest.mark.parametrize("gait, posture", [("trot", "stand"), ("crawl", "crawl")])
def test_a_closed_loop_computes_only_its_observed_sensors_every_step_and_scores_the_same(robot, gait, posture):
    """From an MJCF path, run_cases compiles the engine's sensors at the sample rate except those the
    controller observes (the trot's foot contacts; none for the crawl), which cost 11-17 % of a step when
    all are computed every step: metrics and sampled traces equal, bit for bit, those of a model computing
    every sensor at every step."""
    from kneedesign.sim.engine import observed_sensors, sensor_period_s

    scene, postures = robot
    cases = [Case(name=f"c{i}", posture=postures[posture], slope_rad=0.15 * i, friction=0.5 + 0.4 * i,
                  command=(0.2, 0.0, 0.1)) for i in range(2)]
    every = load_model(scene, trace=True)
    runs = [run_cases(m, cases, sample_hz=50.0, duration_s=1.0, nthread=1, keep_trace=True,
                      controller=make_controller(gait)) for m in (scene, every)]
    for sampled, full in zip(*runs):
        assert sampled.metrics() == full.metrics() and sampled.status == "ok"
        for f in ("giim_rad", "com_m", "foot", "knee", "contacts_m", "qpos"):
            np.testing.assert_array_equal(getattr(sampled.trace, f), getattr(full.trace, f))
    need = observed_sensors(make_controller(gait).observes)
    assert need == ({f"foot_{leg}" for leg in ("LF", "RF", "LH", "RH")} if gait == "trot" else set())
    sampled_model = load_model(scene, trace=True, sample_hz=50.0, every_step=need)
    assert sensor_period_s(sampled_model) > 0.0 and all(sensor_period_s(sampled_model, n) == 0.0 for n in need)


def test_a_model_sampling_a_sensor_the_controller_observes_is_refused(robot):
    scene, postures = robot
    sampled = load_model(scene, trace=True, sample_hz=50.0)  # the feet too
    with pytest.raises(ParameterError, match="foot_LF.*observes"):
        run_cases(sampled, [Case(name="t", posture=postures["stand"])], sample_hz=50.0, duration_s=0.1,
                  controller=make_controller("trot"))

"""The engine's held-case path (one mujoco.batch.Batch of the base model, the cases' fields per
simulation, no model copy per case) records exactly what a mujoco.rollout of per-case model copies
records, diverging cases included (issue 19: results do not change)."""

import math

import mujoco
import numpy as np
import pytest

from kneedesign.sim import engine as E
from kneedesign.sim.engine import Case, Posture, load_model, run_cases

XML = """<mujoco><option timestep="{dt}"/><worldbody>
<geom name="floor" type="plane" size="5 5 .1"/>
<body name="base" pos="0 0 0.3"><freejoint/><geom name="shell" type="box" size=".2 .1 .05" mass="8"/>
  <body name="leg" pos="0.15 0 -0.05"><joint name="hip" type="hinge" axis="0 1 0" damping="0.5"/>
    <geom name="shin" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.02" mass="0.5"/></body>
  <body name="leg2" pos="-0.15 0 -0.05"><joint name="hip2" type="hinge" axis="0 1 0" damping="0.5"/>
    <geom name="shin2" type="capsule" fromto="0 0 0 0 0 -0.2" size="0.02" mass="0.5"/></body>
</body></worldbody>
<actuator><position name="hip" joint="hip" kp="50"/><position name="hip2" joint="hip2" kp="50"/></actuator></mujoco>"""

POSE = Posture(name="pose", q_rad=(("hip", 0.2), ("hip2", -0.2)), base_height_m=0.27)


def _model(tmp_path, dt=0.002):
    p = tmp_path / f"legs{dt}.xml"
    p.write_text(XML.format(dt=dt))
    return load_model(p, trace=False)


def _cases():
    return [Case(name="a", posture=POSE, friction=0.4, slope_rad=0.2, heading_rad=1.0),
            Case(name="b", posture=POSE, friction=1.2, base_mass_delta_kg=2.5, hold_kp_nm_rad=300.0),
            Case(name="c", posture=POSE, slope_rad=0.35, heading_rad=-2.0, base_mass_delta_kg=-1.0,
                 joint_noise_rad=(("hip", 0.05),)),
            Case(name="d", posture=None, friction=0.7)]


def _both(model, cases, nstep, nthread):
    info = E._model_info(model)
    copies, views = [], []
    for i, c in enumerate(cases):
        state, ctrl = E._initial_state(model, info, c)
        fields = E._case_fields(model, info, c, True)
        copies.append((i, E._case_model(model, fields), state, ctrl, None, fields))
        views.append((i, E._CaseView(model, *fields), state, ctrl, None, fields))
    return E._rollout(copies, nstep, nthread), E._batch_rollout(model, views, nstep, nthread), copies, views


@pytest.mark.parametrize("nthread", [1, 2])
def test_batch_path_records_the_copy_path_bit_for_bit(tmp_path, nthread):
    model = _model(tmp_path)
    (s0, d0), (s1, d1), copies, views = _both(model, _cases(), 300, nthread)
    assert np.array_equal(s0, s1) and np.array_equal(d0, d1)
    # what scoring reads of the case model is the copy's
    for (_, m, *_), (_, v, *_) in zip(copies, views):
        for name in ("body_mass", "actuator_gainprm", "actuator_biasprm", "body_inertia", "geom_friction"):
            assert np.array_equal(getattr(m, name), getattr(v, name))
        assert np.array_equal(m.opt.gravity, v.fields["opt.gravity"])


def test_batch_path_diverges_as_the_copy_path(tmp_path):
    """A stiff servo on a coarse timestep blows up: MuJoCo warns and resets; both paths then repeat the
    last record, so the engine reads the same divergence."""
    model = _model(tmp_path, dt=0.02)
    wild = Case(name="wild", posture=POSE, hold_kp_nm_rad=1e5)
    (s0, d0), (s1, d1), _, _ = _both(model, [wild, _cases()[0]], 200, 2)
    assert np.array_equal(s0, s1, equal_nan=True) and np.array_equal(d0, d1, equal_nan=True)
    res = run_cases(model, [wild, _cases()[0]], duration_s=4.0, sample_hz=25.0)
    assert res[0].status == "diverged" and res[1].status == "ok"


def test_held_case_alone_equals_it_inside_a_batch(tmp_path):
    model = _model(tmp_path)
    cases = _cases()
    alone = run_cases(model, [cases[1]], duration_s=1.0, sample_hz=50.0, nthread=1)[0]
    inside = run_cases(model, cases, duration_s=1.0, sample_hz=50.0, nthread=2)[1]
    assert alone.status == "ok" and alone.metrics() == inside.metrics()
    assert math.isfinite(alone.giim_mean_rad)


def _sampled_pair(tmp_path, trace=False, dt=0.002, sample_hz=50.0):
    p = tmp_path / f"legs{dt}.xml"
    p.write_text(XML.format(dt=dt))
    return load_model(p, trace=trace), load_model(p, trace=trace, sample_hz=sample_hz)


@pytest.mark.parametrize("dt, sample_hz", [(0.002, 50.0), (0.001, 30.0)])
def test_sensors_computed_on_sampled_steps_only_give_the_same_sampled_rows(tmp_path, dt, sample_hz):
    """load_model(sample_hz=...) computes the engine's sensors on the rows scoring reads (j = stride,
    2 stride, ..., even after 4 s of accumulated time) and on no other: the records are those of
    the every-step model there, bit for bit, and stale elsewhere."""
    every, sampled = _sampled_pair(tmp_path, dt=dt, sample_hz=sample_hz)
    stride = E._sample_stride(sample_hz, dt)
    assert E.sensor_period_s(every) == 0.0 and E.sensor_period_s(sampled) == pytest.approx(stride * dt)
    nstep = int(round(4.0 / dt)) + 1
    (_, d0), (s1, d1), _, _ = _both(every, _cases(), nstep, 2)
    (_, e0), (t1, e1), _, _ = _both(sampled, _cases(), nstep, 2)
    assert np.array_equal(s1, t1)  # same physics, same state records (the sensors' history left out)
    lay = E._model_info(every).sensors
    engine_cols = slice(lay.contacts_adr, every.nsensordata)  # the engine's sensors follow the file's own
    rows = np.arange(stride, nstep, stride)
    assert np.array_equal(d1[:, rows, engine_cols], e1[:, rows, engine_cols])
    others = np.setdiff1d(np.arange(1, nstep), rows)
    assert not np.array_equal(d1[:, others, engine_cols], e1[:, others, engine_cols])  # really skipped there


def test_sampled_model_scores_as_the_every_step_model(tmp_path):
    """Metrics and traces (held, tilt-table ramp and push: batch and copy paths) are identical."""
    every, sampled = _sampled_pair(tmp_path, trace=True)
    cases = _cases() + [Case(name="tilt", posture=POSE, slope_rad=0.4, tilt_rate_rad_s=0.2, settle_s=0.3),
                        Case(name="push", posture=POSE, push=E.Push((15.0, 0.0, 0.0), 0.5, 0.2))]
    r0 = run_cases(every, cases, duration_s=2.0, sample_hz=50.0, keep_trace=True)
    r1 = run_cases(sampled, cases, duration_s=2.0, sample_hz=50.0, keep_trace=True)
    for a, b in zip(r0, r1):
        assert a.status == "ok" and a.metrics() == b.metrics()
        for name in ("giim_rad", "com_m", "contacts_m", "foot", "base_contact", "knee_force_n"):
            assert np.array_equal(getattr(a.trace, name), getattr(b.trace, name), equal_nan=True)


def test_sampled_model_refuses_another_rate_and_a_controller(tmp_path):
    from kneedesign.errors import ParameterError
    from kneedesign.sim.control import make_controller

    _, sampled = _sampled_pair(tmp_path, trace=True)
    with pytest.raises(ParameterError, match="sample_hz=25"):
        run_cases(sampled, _cases()[:1], duration_s=0.5, sample_hz=25.0)
    with pytest.raises(ParameterError, match="controller"):
        run_cases(sampled, _cases()[:1], duration_s=0.5, sample_hz=50.0, controller=make_controller("hold"))


def test_records_reused_from_call_to_call_give_the_same_results(tmp_path):
    """run_cases(records=...) steps the next batch into the previous batch's memory: same metrics and
    traces as fresh memory, and no result refers to the reused arrays."""
    _, sampled = _sampled_pair(tmp_path, trace=True)
    cases = _cases()
    fresh = run_cases(sampled, cases, duration_s=1.0, sample_hz=50.0, keep_trace=True)
    records: dict = {}
    first = run_cases(sampled, cases[::-1], duration_s=1.0, sample_hz=50.0, keep_trace=True, records=records)
    (arrays,) = records.values()
    kept = {id(a) for a in arrays.values()}
    again = run_cases(sampled, cases, duration_s=1.0, sample_hz=50.0, keep_trace=True, records=records)
    assert {id(a) for a in next(iter(records.values())).values()} == kept  # the same memory, reused
    for a, b, c in zip(fresh, again, first[::-1]):
        assert a.metrics() == b.metrics() == c.metrics()
        assert np.array_equal(a.trace.qpos, c.trace.qpos) and np.array_equal(a.trace.com_m, c.trace.com_m)

"""Physics truths of the scenario engine on a rigid box MJCF generated here (kneedesign.sim.engine)."""

import math

import mujoco
import numpy as np
import pytest

from kneedesign.sim.contacts import (CONTACT_FORCE_MIN_FRACTION, contact_forces_world, ground_contacts_from_sensors,
                                     sensor_layout)
from kneedesign.sim.engine import Case, Push, gravity_vector, load_model, run_cases

L, W, H = 0.10, 0.30, 0.20  # box half-length (x), half-width (y), half-height = CoG height [m]
MASS = 10.0


def box_xml(timestep=0.002, cone="", condim=3):
    return f"""<mujoco><option timestep="{timestep}" {cone}/><worldbody>
<geom name="floor" type="plane" size="5 5 .1" condim="{condim}"/>
<body name="box" pos="0 0 {H}"><freejoint/><geom name="shell" type="box" size="{L} {W} {H}" mass="{MASS}" condim="{condim}"/></body>
</worldbody></mujoco>"""


@pytest.fixture(scope="module")
def box_path(tmp_path_factory):
    p = tmp_path_factory.mktemp("box") / "box.xml"
    p.write_text(box_xml())
    return p


@pytest.fixture(scope="module")
def tilt_results(box_path):
    cases = [Case(name=f"mu{mu}", friction=mu, slope_rad=math.radians(40.0),
                  tilt_rate_rad_s=math.radians(1.0), settle_s=0.3) for mu in (0.8, 0.3)]
    return run_cases(box_path, cases, sample_hz=100.0, duration_s=36.0, nthread=2, keep_trace=True)


def test_gravity_vector_convention():
    a = math.radians(30.0)
    np.testing.assert_allclose(gravity_vector(a, 0.0), 9.81 * np.array([-math.sin(a), 0.0, -math.cos(a)]), atol=1e-12)
    # heading +90 deg: the robot is yawed left of uphill, so uphill is on its right (-y).
    np.testing.assert_allclose(gravity_vector(a, math.pi / 2), 9.81 * np.array([0.0, math.sin(a), -math.cos(a)]), atol=1e-12)
    assert np.linalg.norm(gravity_vector(np.radians([0, 10, 50]), 1.0), axis=1) == pytest.approx(9.81)


def test_box_with_mu_above_l_over_h_tips_at_atan_l_over_h(tilt_results):
    r = tilt_results[0]
    assert r.status == "ok" and r.failure_mode == "tumble"
    assert math.degrees(r.failure_slope_rad) == pytest.approx(math.degrees(math.atan(L / H)), abs=1.0)
    assert r.com_drift_m < 0.05  # it did not slide before tipping


def test_box_with_mu_below_l_over_h_slides_at_atan_mu(tilt_results):
    r = tilt_results[1]
    assert r.status == "ok" and r.failure_mode == "slide"
    assert math.degrees(r.failure_slope_rad) == pytest.approx(math.degrees(math.atan(0.3)), abs=1.0)
    # No tipping: never tumbled, and the GIIM stayed positive while the box stood still (once it
    # slides it may rock onto its downhill edge: two contacts, GIIM <= 0 by definition).
    assert not r.tumbled
    tr = r.trace
    still = (tr.t_s > r.case.settle_s) & (tr.com_drift_m < 1e-3)
    assert still.sum() > 1000 and tr.giim_rad[still].min() > 0.0


def test_resting_box_margins_match_the_closed_form(box_path):
    # Flat: the x faces limit (atan(L/h)); heading 90 deg on a 30 deg slope: the x faces see the slope
    # sideways, margin asin(L cos a / sqrt(h^2 + L^2)), the y faces atan(W/h) - a.
    a = math.radians(30.0)
    flat, side = run_cases(box_path, [Case(name="flat"), Case(name="side", slope_rad=a, heading_rad=math.pi / 2)],
                           duration_s=1.0)
    assert flat.giim_min_rad == pytest.approx(math.atan(L / H), abs=2e-3)
    assert flat.cog_height_m == pytest.approx(H, abs=1e-3) and flat.com_drift_m < 1e-4
    expect = min(math.asin(L * math.cos(a) / math.hypot(H, L)), math.atan(W / H) - a)
    assert side.giim_min_rad == pytest.approx(expect, abs=3e-3)
    assert side.giim_mean_rad == pytest.approx(expect, abs=3e-3)
    assert not side.tumbled and side.com_drift_m < 1e-3
    # The same slope facing uphill (heading 0) is past atan(L/h): the box tips over.
    (up,) = run_cases(box_path, [Case(name="up", slope_rad=a, heading_rad=0.0)], duration_s=2.0)
    assert up.tumbled and up.giim_min_rad < 0.0


def test_gia_from_contact_force_matches_finite_differenced_com_velocity(box_path):
    # Sampled at every step: the state after step k is integrated with the acceleration that
    # mj_forward finds at it, so g - (v_k+1 - v_k)/dt must equal -(F_contact + F_push)/m, including
    # the impacts of the sliding box's rocking.
    a = math.radians(30.0)
    sliding = Case(name="slide", slope_rad=a, friction=0.2, settle_s=0.2)
    pushed = Case(name="push", friction=0.5, push=Push(force_n=(100.0, 0.0, 0.0), start_s=0.3, duration_s=1.0))
    dt = 0.002
    res = run_cases(box_path, [sliding, pushed], sample_hz=1.0 / dt, duration_s=1.2, keep_trace=True)
    for r, expect_a in zip(res, (9.81 * (math.sin(a) - 0.2 * math.cos(a)), 100.0 / MASS - 0.5 * 9.81)):
        tr = r.trace
        a_fd = np.diff(tr.com_vel_m_s, axis=0) / dt
        g = gravity_vector(r.case.slope_rad, 0.0)
        sel = (tr.t_s[:-1] > 0.45) & (tr.t_s[:-1] < 1.15)
        np.testing.assert_allclose(tr.gia_m_s2[:-1][sel], (g - a_fd)[sel], atol=0.02)
        # The body really accelerates: the mean of g - a_gi is the expected a_com.
        mean_a = np.linalg.norm((g - tr.gia_m_s2[:-1][sel]).mean(axis=0))
        assert mean_a == pytest.approx(expect_a, rel=0.05)  # rocking shifts the mean friction a little


def test_single_case_equals_the_same_case_in_a_batch(box_path):
    target = Case(name="t", slope_rad=math.radians(12.0), heading_rad=0.4, friction=0.6, base_mass_delta_kg=2.0,
                  push=Push((20.0, 5.0, 0.0), 0.5, 0.2))
    others = [Case(name="a", slope_rad=0.3, friction=0.3), Case(name="b", friction=1.1, base_mass_delta_kg=-3.0),
              Case(name="c", slope_rad=0.1, push=Push((0.0, 50.0, 0.0), 0.2, 0.1))]
    (alone,) = run_cases(box_path, [target], duration_s=1.5, nthread=1)
    batch = run_cases(box_path, [others[0], target, others[1], others[2]], duration_s=1.5, nthread=2)
    assert batch[1].metrics() == alone.metrics()
    assert batch[0].metrics() != alone.metrics()


def test_runaway_rollout_is_marked_diverged(box_path):
    wild = Case(name="wild", push=Push((1e6, 0.0, 0.0), 0.0, 0.5))
    ok = Case(name="ok")
    res = run_cases(box_path, [wild, ok], duration_s=0.6)
    assert res[0].status == "diverged" and "qvel" in res[0].reason
    assert res[1].status == "ok"


def test_bad_case_is_an_error_not_a_crash(box_path):
    res = run_cases(box_path, [Case(name="heavy", base_mass_delta_kg=-15.0), Case(name="ok")], duration_s=0.5)
    assert res[0].status == "error" and "base_mass_delta_kg" in res[0].reason and res[1].status == "ok"


@pytest.mark.parametrize("condim", [1, 3, 4, 6])
@pytest.mark.parametrize("cone", ['cone="pyramidal"', 'cone="elliptic"'])
def test_contact_forces_and_sensed_contacts_equal_mj_contact_force(cone, condim):
    m = load_model(mujoco.MjSpec.from_string(box_xml(cone=cone, condim=condim)))
    m.opt.gravity[:] = gravity_vector(0.2, 0.3)
    d = mujoco.MjData(m)
    for _ in range(200):
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)  # contacts and sensors of the same state
    assert d.ncon >= 4
    ours = contact_forces_world(m, d)
    f6 = np.zeros(6)
    ref = np.zeros((d.ncon, 3))
    for i in range(d.ncon):
        mujoco.mj_contactForce(m, d, i, f6)
        ref[i] = d.contact.frame[i].reshape(3, 3).T @ f6[:3]
    np.testing.assert_allclose(ours, ref, atol=1e-9)
    # The recorded sensors: the floor's force on the box is minus the sum of what the box applies,
    # and the support points are the contacts carrying load.
    gc = ground_contacts_from_sensors(d.sensordata[None], sensor_layout(m), MASS * 9.81)
    box_is_geom2 = m.geom_bodyid[d.contact.geom[:, 1]] > 0
    on_box = np.where(box_is_geom2[:, None], ref, -ref)
    np.testing.assert_allclose(gc.force_n[0], on_box.sum(axis=0), atol=1e-6)
    if condim > 1:  # at rest the ground carries the weight: total contact force = -m g
        np.testing.assert_allclose(gc.force_n[0], -MASS * m.opt.gravity, rtol=1e-3, atol=1e-3)
    else:  # frictionless: the force is normal to the floor
        np.testing.assert_allclose(gc.force_n[0, :2], 0.0, atol=1e-9)
    loaded = np.abs(on_box[:, 2]) > CONTACT_FORCE_MIN_FRACTION * MASS * 9.81
    sensed = gc.points_m[0][~np.isnan(gc.points_m[0, :, 0])]
    assert len(sensed) == loaded.sum() >= 4
    np.testing.assert_allclose(np.sort(sensed, axis=0), np.sort(d.contact.pos[loaded], axis=0), atol=1e-12)
    assert not gc.base[0] and gc.other[0] and not gc.foot.any()  # the box is neither base nor foot
    # Several rows at once: the same state twice gives the same per-sample results.
    two = ground_contacts_from_sensors(np.vstack([d.sensordata, d.sensordata]), sensor_layout(m), MASS * 9.81)
    np.testing.assert_allclose(two.force_n, np.vstack([gc.force_n, gc.force_n]))
    np.testing.assert_array_equal(two.points_m[1], gc.points_m[0])


def test_a_compiled_model_without_the_sensors_is_refused(box_path):
    from kneedesign.errors import InputFileError

    with pytest.raises(InputFileError, match="contact sensors"):
        run_cases(mujoco.MjModel.from_xml_path(str(box_path)), [Case()], duration_s=0.1)
    from kneedesign.errors import ParameterError

    with pytest.raises(ParameterError, match="keep_trace"):  # a sweep's model has no per-foot sensors
        run_cases(load_model(box_path, trace=False), [Case()], duration_s=0.1, keep_trace=True)
    # The sensors are passive: the sensed model steps exactly like the file's own.
    plain, sensed = mujoco.MjModel.from_xml_path(str(box_path)), load_model(box_path)
    assert sensed.nsensor > plain.nsensor == 0
    states = []
    for m in (plain, sensed):
        m.opt.gravity[:] = gravity_vector(0.3, 0.5)
        d = mujoco.MjData(m)
        for _ in range(300):
            mujoco.mj_step(m, d)
        states.append(np.concatenate([d.qpos, d.qvel]))
    np.testing.assert_array_equal(states[0], states[1])
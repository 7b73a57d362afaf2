"""Gait metrics (kneedesign.sim.gait, issue 14 section 5): analytic cases of the helpers and physical
checks on the paper robot (no progress without a command, contact slip apart from CoM drift, torques)."""

import math

import mujoco
import numpy as np
import pytest

from kneedesign.sim import gait
from kneedesign.sim.control import SineController
from kneedesign.sim.engine import Case, Push, load_model, run_cases
from kneedesign.sim.postures import load_postures


@pytest.fixture(scope="module")
def robot(paper_build):
    scene = paper_build.out_dir / "mjcf" / "scene.xml"
    return scene, load_postures(paper_build.out_dir, load_model(scene))


def test_windowed_mean_uses_complete_windows_only():
    t = np.arange(0.0, 2.5, 0.01)  # two complete 1 s windows and half of a third
    x = np.where(t < 1.0, 1.0, 3.0)
    x[t >= 2.0] = 100.0  # the incomplete window is left out
    assert gait.windowed_mean(t, x) == pytest.approx(2.0)
    assert math.isnan(gait.windowed_mean(t[:50], x[:50]))


def test_switch_dip_is_the_drop_below_the_mean_before_the_switch():
    t = np.arange(0.0, 1.0, 0.01)
    giim = np.full(len(t), 0.5)
    k = 50
    giim[k:k + 3] = 0.2  # dips by 0.3 rad at the switch
    switch = np.zeros(len(t), bool)
    switch[k] = True
    assert gait.switch_dip(t, giim, switch) == pytest.approx(0.3)
    flags = np.zeros((len(t), 2), bool)
    flags[k:, 1] = True
    np.testing.assert_array_equal(gait.contact_switches(flags), switch)


def test_cost_of_transport_and_torque_saturation_by_hand():
    k = 11
    t = np.linspace(0.0, 1.0, k)
    com = np.stack([0.2 * t, np.zeros(k), np.full(k, 0.5)], axis=1)  # 0.2 m/s along x
    tau = np.tile([10.0, -80.0], (k, 1))
    qd = np.tile([1.0, 0.125], (k, 1))  # |tau qd| = 10 + 10 = 20 W
    out = gait.gait_values(t, np.ones(k, bool), np.zeros(k), com, np.array([1.0, 0, 0]), np.zeros((k, 3)),
                           np.zeros(k), np.zeros((k, 3)), None, None, None, np.array([0, 0, 1.0]), None, tau, qd,
                           np.array([80.0, 80.0]), weight_n=100.0)
    assert out["cost_of_transport"] == pytest.approx(20.0 / (100.0 * 0.2))
    assert out["torque_sat_frac"] == 1.0  # the second joint sits at its 80 N m limit
    assert out["progress_uphill_m"] == pytest.approx(0.2) and out["progress_m_s"] == pytest.approx(0.2)


def test_zero_command_on_flat_ground_makes_no_progress_and_a_command_is_the_error(robot):
    scene, postures = robot
    cases = [Case(name="still", posture=postures["stand"], hold_kp_nm_rad=2000.0),
             Case(name="asked", posture=postures["stand"], hold_kp_nm_rad=2000.0, command=(0.3, -0.4, 0.5))]
    still, asked = run_cases(scene, cases, duration_s=1.5, keep_trace=True)
    # the base only trembles on its soft contacts after settling (mm/s)
    assert abs(still.progress_m_s) < 1e-3 and still.cmd_lin_err_m_s < 5e-3 and still.cmd_yaw_err_rad_s < 5e-3
    # a held posture does not follow the command: its error is the command itself
    assert asked.cmd_lin_err_m_s == pytest.approx(0.5, abs=5e-3)
    assert asked.cmd_yaw_err_rad_s == pytest.approx(0.5, abs=5e-3)
    assert still.switches_per_s == 0.0 and still.contact_frac_LF_foot == 1.0 and still.contact_frac_LF_knee == 0.0


def test_slip_counts_sliding_feet_not_a_lean_and_com_drift_counts_both(robot):
    scene, postures = robot
    lean = Case(name="lean", posture=postures["stand"], friction=1.0, hold_kp_nm_rad=200.0,
                push=Push((0.0, 150.0, 0.0), 0.4, 1.0))  # sideways push: the body leans on the compliant hold
    slide = Case(name="slide", posture=postures["stand"], slope_rad=math.radians(30.0), friction=0.3, settle_s=0.2,
                 hold_kp_nm_rad=2000.0)  # mu below tan(30 deg): the whole robot slides down
    r_lean, r_slide = run_cases(scene, [lean, slide], duration_s=1.2, keep_trace=True)
    assert r_lean.com_drift_m > 0.015 and r_lean.slip_m < 0.2 * r_lean.com_drift_m
    # the whole robot slides: each foot slides about as far as the CoM while it touches (the feet
    # hop now and then, and off the ground nothing counts)
    assert r_slide.com_drift_m > 0.5 and 0.75 * r_slide.com_drift_m < r_slide.slip_m < 1.05 * r_slide.com_drift_m


def test_recorded_joint_torques_are_mujocos_actuator_forces(robot):
    scene, postures = robot
    case = Case(name="wave", posture=postures["stand"], hold_kp_nm_rad=2000.0)
    (r,) = run_cases(scene, [case], duration_s=0.6, keep_trace=True, controller=SineController(0.2, 2.0))
    tr = r.trace
    m = load_model(scene)
    m.actuator_gainprm[:, 0] = 2000.0
    m.actuator_biasprm[:, 1] = -2000.0
    d = mujoco.MjData(m)
    dof = [m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)] for j in tr.joint_names]
    for k in (5, 17, 29):
        d.qpos[:] = tr.qpos[k]
        d.qvel[:] = 0.0
        d.qvel[dof] = tr.joint_vel_rad_s[k]
        d.ctrl[:] = tr.joint_target_rad[k]
        mujoco.mj_forward(m, d)
        np.testing.assert_allclose(tr.joint_torque_nm[k], d.actuator_force, rtol=1e-9, atol=1e-9)
    assert np.abs(tr.joint_torque_nm).max() > 10.0  # the sine really loads the joints


def test_held_postures_get_the_contact_metrics_when_asked_and_nothing_else_changes(robot):
    """The per-limb sensors are passive: limb_contacts fills slip_m and the contact metrics of a held posture
    (NaN without it) and leaves every other metric bit-identical; a robot sliding down a slope with mu below
    tan(slope) shows slip_m about as large as its CoM drift, a robot holding still shows none."""
    scene, postures = robot
    cases = [Case(name="hold", posture=postures["crawl"], slope_rad=math.radians(10.0), friction=0.8,
                  hold_kp_nm_rad=2000.0),
             Case(name="slide", posture=postures["stand"], slope_rad=math.radians(30.0), friction=0.3, settle_s=0.2,
                  hold_kp_nm_rad=2000.0)]
    plain = run_cases(scene, cases, duration_s=1.0)
    asked = run_cases(scene, cases, duration_s=1.0, limb_contacts=True)
    contact = {"slip_m", "switches_per_s", "giim_switch_dip_rad", "peak_knee_force_n"} | \
        {k for k in asked[0].metrics() if k.startswith("contact_frac_")}
    for a, b in zip(plain, asked):
        ma, mb = a.metrics(), b.metrics()
        assert all(ma[k] is None for k in contact if k != "peak_knee_force_n") and mb["slip_m"] is not None
        assert {k: v for k, v in ma.items() if k not in contact} == {k: v for k, v in mb.items() if k not in contact}
    hold, slide = asked
    assert hold.slip_m < 1e-3 and hold.contact_frac_LF_knee == 1.0
    assert slide.com_drift_m > 0.3 and 0.75 * slide.com_drift_m < slide.slip_m < 1.05 * slide.com_drift_m


def test_switch_dip_equals_its_definition_on_masks_bit_for_bit():
    """The windows are found by binary search and padded into one array; they hold the samples the
    definition's masks select (t_s - half <= t < t_s before, t_s - half <= t <= t_s + half around), so the
    dip is the same: to the bit with windows under 8 samples (0.1 s at 50 Hz, as the studies sample), where a
    slice's sum is sequential; to rounding with dozens (1 s), whose slices numpy sums pairwise."""
    rng = np.random.default_rng(3)
    for half_s, p in ((0.1, 0.2), (0.1, 0.9), (1.0, 0.2), (1.0, 0.9)):
        for _ in range(20):
            t = np.round(np.cumsum(rng.choice([0.02, 0.02, 0.04], size=300)), 12)
            giim = rng.normal(size=300)
            switch = rng.random(300) < p
            dips = []
            for k in np.flatnonzero(switch):
                before = (t >= t[k] - half_s - gait.TIME_EDGE_S) & (t < t[k])
                near = (t >= t[k] - half_s - gait.TIME_EDGE_S) & (t <= t[k] + half_s + gait.TIME_EDGE_S)
                if before.any():
                    dips.append(giim[before].mean() - giim[near].min())
            if half_s < 0.15:
                assert gait.switch_dip(t, giim, switch, half_s) == float(np.mean(dips))
            else:
                assert gait.switch_dip(t, giim, switch, half_s) == pytest.approx(float(np.mean(dips)), rel=1e-13)

"""The trot: tracks a forward command on flat ground and up a 20 deg plane, goes straight, stands at zero.

A minimal stepping loop (tests/gait_loop.py; the closed-loop engine will host gaits) runs the controller alone.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gait_loop import acceptance_cases, run, slope_model
from kneedesign.gaits.params import load_gait
from kneedesign.gaits.trot import TrotController, yaw_of


def _walk(scene: str, commands, duration_s: float, slope_deg: float = 0.0):
    m = slope_model(scene, slope_deg)
    r = run(m, TrotController.from_model(m, load_gait("trot")), np.asarray(commands, float), duration_s)
    v = (r.end_m[:, :2] - r.start_m[:, :2]) / r.span_s
    yaw_err = yaw_of(r.quat_end) - yaw_of(np.tile([1.0, 0, 0, 0], (len(v), 1)))
    return v, np.degrees(np.arctan2(np.sin(yaw_err), np.cos(yaw_err))), r


@pytest.mark.parametrize("preset", ["stock", "paper"])
def test_trot_tracks_forward_command_goes_straight_and_stands_at_zero(request, preset):
    build = request.getfixturevalue(f"{preset}_build")
    v, heading_deg, r = _walk(str(build.out_dir / "mjcf" / "scene.xml"), [[0.3, 0.0, 0.0], [0.0, 0.0, 0.0]], 10.0)
    assert abs(v[0, 0] - 0.3) < 0.2 * 0.3, v          # mean speed within 20 % of the command
    assert abs(v[0, 1]) < 0.03 and abs(v[1]).max() < 0.03, v
    assert np.abs(heading_deg).max() < 5.0, heading_deg   # heading drift over 10 s
    assert not r.base_contact.any()


def test_stance_starts_where_the_foot_was_sent_and_sweeps_back_at_the_command(stock_build):
    """With a latched touchdown offset, stance starts there (not at the nominal stride) and moves back at v."""
    import mujoco
    from kneedesign.gaits import LegChain, shank_point_m
    from kneedesign.gaits.trot import gait_geometry, trot_foot_targets
    m = mujoco.MjModel.from_xml_path(str(stock_build.out_dir / "mjcf" / "scene.xml"))
    p = load_gait("trot", {"raibert_gain_s": 0.2})
    geo = gait_geometry(LegChain.from_model(m), shank_point_m(m, "foot"))
    cmd, v = np.array([[0.3, 0.0, 0.0]]), np.array([[0.1, 0.0, 0.0]])
    td = np.full((1, 4, 2), 0.05)
    dt = 0.01
    a, st_a = trot_foot_targets(p, geo, np.array([0.0]), cmd, np.zeros(1), v, touchdown_m=td)
    b, st_b = trot_foot_targets(p, geo, np.array([dt]), cmd, np.zeros(1), v, touchdown_m=td)
    lf = 0                                               # LF starts its stance at t = 0
    assert st_a[0, lf] and st_b[0, lf]
    np.testing.assert_allclose(a[0, lf, :2], geo.nominal_xy_m[lf] + td[0, lf], atol=1e-12)
    np.testing.assert_allclose((b[0, lf, 0] - a[0, lf, 0]) / dt, -0.3, rtol=1e-9)   # feet sweep back at v_cmd
    _, _, proposal = trot_foot_targets(p, geo, np.array([0.0]), cmd, np.zeros(1), v, full=True)
    T_st = p.duty * p.period_s                          # Raibert: v T_st / 2 + k (v - v_cmd), bounded
    np.testing.assert_allclose(proposal[0, :, 0], 0.3 * T_st / 2 + max(-p.raibert_max_m, p.raibert_gain_s * -0.2))


def test_gait_parameters_are_validated_in_one_line():
    from kneedesign.errors import ParameterError
    assert load_gait("trot").duty == 0.75
    with pytest.raises(ParameterError, match=r"trot.duty = 1.5 is outside the valid range \[0.5, 0.9\]"):
        load_gait("trot", {"duty": 1.5})
    with pytest.raises(ParameterError, match="unknown trot parameter 'gain'"):
        load_gait("trot", {"gain": 1.0})


def test_trot_climbs_a_20_deg_plane_and_holds_still_on_it(stock_build):
    """Uphill is +x (gravity rotated). The 0.45 s / duty 0.6 trot slid downhill at 0.1-0.25 m/s at zero command
    (stance restarted from the nominal stride, undoing the Raibert shift; hard touchdowns; flight phases).
    Now measured 0.24-0.26 of 0.3 m/s and -0.03 m/s at zero command over 10 s (8 robots, mu 0.8)."""
    v, heading_deg, r = _walk(str(stock_build.out_dir / "mjcf" / "scene.xml"), [[0.3, 0.0, 0.0], [0.0, 0.0, 0.0]],
                              6.0, slope_deg=20.0)
    assert v[0, 0] > 0.7 * 0.3, v                      # progress uphill
    assert abs(v[1, 0]) < 0.05, v                      # (almost) no downhill drift at zero command
    assert np.abs(heading_deg).max() < 10.0, heading_deg
    assert not r.base_contact.any()


def test_the_fused_controller_call_equals_the_gait_functions_it_fuses(stock_build):
    """TrotController.__call__ runs the steps of trot_foot_targets / inverse / weight_feedforward_rad in one pass
    (for speed); over a sequence of observations (touchdowns latched, feet not touching) it gives their targets."""
    import mujoco
    from types import SimpleNamespace
    from kneedesign.gaits.kinematics import inverse
    from kneedesign.gaits.trot import (WALK_KNEE_SIGN, first_order, heading_yaw_rate, support_shift_m,
                                       trot_foot_targets, weight_feedforward_rad)
    m = mujoco.MjModel.from_xml_path(str(stock_build.out_dir / "mjcf" / "scene.xml"))
    ctl = TrotController.from_model(m)
    p, geo, rng, B, dt = ctl.p, ctl.geo, np.random.default_rng(0), 5, 1.0 / ctl.control_hz

    def obs(k):
        g = np.array([0.2, -0.1, -1.0]) + 0.05 * rng.normal(size=(B, 3))
        quat = np.concatenate([np.ones((B, 1)), 0.1 * rng.normal(size=(B, 3))], axis=1)
        return SimpleNamespace(time_s=np.full(B, 0.3 + k * dt), base_quat_wxyz=quat / np.linalg.norm(quat, axis=1)[:, None],
                               base_lin_vel_b_m_s=0.2 * rng.normal(size=(B, 3)), command=rng.normal(size=(B, 3)) * 0.4,
                               projected_gravity_b=g / np.linalg.norm(g, axis=1)[:, None],
                               foot_contact=rng.random((B, 4)) < 0.7)
    o = obs(0)
    ctl.reset(o)
    t0, yaw0, v, g, td, was = o.time_s, yaw_of(o.base_quat_wxyz), o.base_lin_vel_b_m_s, o.projected_gravity_b, None, np.ones((B, 4), bool)
    for k in range(1, 80):  # past start_heading_s (1 s): both heading gains
        o = obs(k)
        t = o.time_s - t0
        v = first_order(v, o.base_lin_vel_b_m_s, dt, p.velocity_filter_s)
        g = first_order(g, o.projected_gravity_b, dt, p.gravity_filter_s)
        gain = p.start_heading_gain_1_s if t[0] < p.start_heading_s else p.heading_gain_1_s
        yr = heading_yaw_rate(replace(p, heading_gain_1_s=gain), o.command, yaw_of(o.base_quat_wxyz),
                              yaw0 + t * o.command[:, 2])
        shift = support_shift_m(p, g)
        _, stance, proposal = trot_foot_targets(p, geo, t, o.command, yr, v, shift, td, full=True)
        td = proposal if td is None else np.where((stance & ~was)[..., None], proposal, td)
        was = stance
        feet, _ = trot_foot_targets(p, geo, t, o.command, yr, v, shift, td)
        feet[..., 2] -= np.where(stance & ~o.foot_contact, p.reach_m, 0.0)
        q, _ = inverse(geo.chain, feet, geo.foot_m, WALK_KNEE_SIGN)
        q = q + weight_feedforward_rad(geo, q, stance, o.projected_gravity_b * ctl.g_m_s2, ctl.mass_kg, ctl.kp_nm_rad)
        np.testing.assert_allclose(ctl(o), q.reshape(B, 12), atol=1e-12)


def test_trot_holds_its_heading_through_the_start_from_the_stand(stock_build):
    """Landing from the engine's start drop with 1 deg joint noise and accelerating from rest to 0.3 m/s yawed
    two of benchmarks/gait_acceptance.py's 128 flat robots 11-12 deg within 0.6 s with the steady heading gain
    (1 /s); the start's stiffer hold (start_heading_gain_1_s for start_heading_s) keeps them under 10 deg. These
    are those two robots (the acceptance's randomisation, seed 15), 1.5 s each."""
    from kneedesign.sim.control import make_controller
    from kneedesign.sim.engine import run_cases

    scene, cases = acceptance_cases(stock_build, "stand", 0.3, 94)
    res = run_cases(scene, [cases[93], cases[20]], sample_hz=50.0, duration_s=1.5, nthread=1, keep_trace=True,
                    controller=make_controller("trot"))
    for r in res:
        assert r.status == "ok", r.reason
        yaw = np.unwrap(yaw_of(r.trace.base_quat_wxyz))
        assert np.degrees(np.abs(yaw - yaw[0]).max()) < 10.0

"""The knee crawl: rolls on its knee wheels at the command with its feet touching, and names the binding limit of a
design that cannot crawl. Kinematic truths first (exact), then one short run through the engine."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kneedesign.gaits.crawl import (CrawlController, CrawlLimitError, crawl_geometry, crawl_limits, crawl_targets,
                                    foot_contact_angle_rad, joint_targets)
from kneedesign.gaits.kinematics import forward
from kneedesign.gaits.params import load_gait
from kneedesign.sim.engine import Case, load_model, run_cases


@pytest.fixture(scope="module")
def paper_model(paper_build):
    return load_model(paper_build.out_dir / "mjcf" / "scene.xml")


def test_wheel_radius_is_measured_from_the_geoms(paper_model):
    # the paper preset's wheel is 0.10 m; its collision hulls are a 32-gon of that radius (chord sag < 0.5 mm)
    assert crawl_geometry(paper_model).wheel_radius_m == pytest.approx(0.10, abs=5e-4)


@pytest.mark.parametrize("terrain, settings", [("slabs", {}), ("linear_slope", {"angle_deg": 20.0})])
def test_wheel_radius_and_limits_are_the_designs_on_heightfield_terrain(paper_build, paper_model, terrain, settings):
    """The radius and the stance clearance are the design's: a heightfield floor (its geom at the field's lowest
    height, not under the robot) read r = -3.6 m on slabs, and every crawl-on-slabs case of the testbed failed."""
    from kneedesign.sim.terrain import make_terrain

    model = load_model(paper_build.out_dir / "mjcf" / "scene.xml", terrain=make_terrain(terrain, settings))
    assert crawl_geometry(model).wheel_radius_m == pytest.approx(0.10, abs=5e-4)
    lim, flat = crawl_limits(model), crawl_limits(paper_model)
    assert lim.binding is None
    assert lim.clearance_m == pytest.approx(flat.clearance_m, abs=1e-12)
    assert lim.max_speed_m_s == pytest.approx(flat.max_speed_m_s, rel=1e-12)


def test_stance_pose_puts_wheels_on_the_ground_and_feet_exactly_at_their_press(paper_model):
    p = load_gait("crawl")
    geo = crawl_geometry(paper_model)
    s_c, side = foot_contact_angle_rad(geo, p.foot_press_m)
    from kneedesign.gaits.crawl import wheel_centre_m
    centres = wheel_centre_m(geo, p, np.zeros((1, 4)), np.zeros((1, 4)))
    q = joint_targets(geo, centres, s_c[None, :])
    wheel = forward(geo.chain, q, geo.wheel_m)[0]
    foot = forward(geo.chain, q, geo.foot_m)[0]
    # base frame, level: the ground is at z = -base_height_m
    np.testing.assert_allclose(wheel, centres[0], atol=1e-9)
    np.testing.assert_allclose(wheel[:, 2] + p.base_height_m, geo.wheel_radius_m, atol=1e-9)
    np.testing.assert_allclose(foot[:, 2] + p.base_height_m, geo.foot_radius_m - p.foot_press_m, atol=1e-9)
    # front feet trail their knees, hind feet lead theirs (the crawl keyframe's shank directions)
    assert np.all((foot[:, 0] - wheel[:, 0]) * np.array([1, 1, -1, -1]) < 0)
    assert np.array_equal(side, [1.0, 1.0, -1.0, -1.0])
    # the knees lie a thigh from their hips at the base height: front ahead, hind behind
    assert np.all(wheel[:2, 0] > 0.5) and np.all(wheel[2:, 0] < -0.5)


def test_stance_rolls_the_wheel_at_the_hip_speed_and_swing_lands_it_rolling(paper_model):
    """In stance the wheel centre is fixed in the base frame and the shank turns at v/r (rolling without slip);
    the swing's shank angle and rate join the stance's at touchdown (no skid)."""
    p = load_gait("crawl")
    geo = crawl_geometry(paper_model)
    s_c, side = foot_contact_angle_rad(geo, p.foot_press_m)
    cmd = np.array([[0.25, 0.0, 0.0]])
    dt = 1e-4

    def at(t):
        return crawl_targets(p, geo, np.array([t]), cmd, np.zeros(1), s_c, side)

    t = 0.3 * p.period_s                                  # LF (phase 0) and RH mid-stance
    (c0, s0, st0), (c1, s1, st1) = at(t), at(t + dt)
    assert st0[0, 0] and st0[0, 3]
    np.testing.assert_allclose(c1[0, [0, 3]], c0[0, [0, 3]], atol=1e-12)
    np.testing.assert_allclose((s1 - s0)[0, [0, 3]] / dt * geo.wheel_radius_m, 0.25, rtol=1e-9)
    # LF lands at phase 0 of the next cycle: angle continuous, rate equal to the rolling rate
    t_td, eps = p.period_s, 1e-6
    (_, s_a, st_a), (_, s_a2, _) = at(t_td - eps), at(t_td - 2 * eps)
    (_, s_b, st_b), (_, s_b2, _) = at(t_td + eps), at(t_td + 2 * eps)
    assert not st_a[0, 0] and st_b[0, 0]
    omega = 0.25 / geo.wheel_radius_m
    assert abs(s_b[0, 0] - s_a[0, 0]) < 10 * omega * eps
    assert (s_a[0, 0] - s_a2[0, 0]) / eps == pytest.approx(omega, rel=1e-3)      # swing's end rate
    assert (s_b2[0, 0] - s_b[0, 0]) / eps == pytest.approx(omega, rel=1e-6)      # stance's rate
    # no stance turns a shank past its foot's contact angle towards the ground (the foot would dig in)
    ts = np.linspace(0.0, p.period_s, 401)
    _, s, stance = crawl_targets(p, geo, ts, np.tile(cmd, (len(ts), 1)), np.zeros(len(ts)), s_c, side)
    assert np.all((side * (s - s_c))[stance] >= -1e-12)


def test_crawl_on_flat_ground_tracks_the_command_on_knees_and_feet(paper_build, paper_model):
    """One heavy, low-friction robot (mu 0.6, +5 kg), 0.3 m/s for 4 s: the paper's randomisation's worst corner."""
    from kneedesign.sim.control import make_controller
    from kneedesign.sim.postures import load_postures

    crawl = load_postures(paper_build.out_dir, paper_model)["crawl"]
    case = Case(name="crawl", friction=0.6, base_mass_delta_kg=5.0, posture=crawl, command=(0.3, 0.0, 0.0),
                settle_s=1.0)
    (r,) = run_cases(paper_model, [case], duration_s=4.0, controller=make_controller("crawl"), nthread=1,
                     keep_trace=True)
    m = r.metrics()
    assert m["status"] == "ok", m["reason"]
    assert m["progress_m_s"] == pytest.approx(0.3, rel=0.2), m
    assert not m["base_contact"] and not m["tumbled"]
    tr = r.trace
    scored = tr.t_s >= case.settle_s
    yaw = 2 * np.arctan2(tr.base_quat_wxyz[:, 3], tr.base_quat_wxyz[:, 0])
    assert np.degrees(np.abs(yaw[scored] - yaw[0]).max()) < 5.0
    assert np.all(tr.knee[scored].mean(axis=0) > 0.5)                     # the knees carry it
    assert np.all(tr.foot[scored][:, 2:].any(axis=0))                    # hind feet planted at lift-off
    assert (tr.foot & tr.knee)[scored].any()                              # knee and foot of one leg together
    assert np.median(tr.cog_height_m[scored]) < 0.15                      # a crawl, not a walk


def test_a_design_without_knee_wheels_is_refused_naming_the_limit(stock_build):
    model = load_model(stock_build.out_dir / "mjcf" / "scene.xml")
    with pytest.raises(CrawlLimitError, match="knee_wheel binds"):
        crawl_limits(model)
    from kneedesign.sim.control import make_controller
    with pytest.raises(CrawlLimitError, match="knee_wheel"):
        run_cases(model, [Case(command=(0.3, 0.0, 0.0))], duration_s=0.5, controller=make_controller("crawl"),
                  nthread=1)


@pytest.mark.parametrize("overrides, limit, needle", [
    ({"base_height_m": 0.4}, "reach", "a thigh reaches"),                       # hip 0.3 m over the wheel
    ({"foot_press_m": 0.04}, "clearance", "shin"),                              # the shin meets the ground
    ({"torque_limit_nm": 40.0}, "hfe_torque", "2.88 stance legs"),              # 51 N m on the thigh lever
])
def test_the_binding_limit_is_named_with_its_value(paper_model, overrides, limit, needle):
    lim = crawl_limits(paper_model, load_gait("crawl", overrides))
    assert lim.binding == limit and needle in lim.detail
    with pytest.raises(CrawlLimitError, match=f"cannot crawl: {limit} binds"):
        CrawlController.from_model(paper_model, load_gait("crawl", overrides))


def test_the_paper_design_can_crawl_and_its_speed_is_bounded_by_the_knee_rate(paper_model):
    p = load_gait("crawl")
    lim = crawl_limits(paper_model, p)
    assert lim.binding is None
    # the swing turns the shank back by v T_stance / r in T_swing: its peak rate is the KFE limit at max speed
    assert lim.speed_limit == "kfe_speed" and 0.3 <= lim.max_speed_m_s < p.max_speed_m_s
    assert lim.hfe_torque_nm == pytest.approx(paper_model.body_subtreemass[1] * 9.81 / 2 * 0.2848, rel=0.01)
    assert math.isfinite(lim.clearance_m) and lim.clearance_m >= p.min_clearance_m


def test_simulate_with_the_crawl_on_the_stock_robot_exits_2_naming_the_limit(stock_build, tmp_path, capsys):
    from kneedesign.cli import main

    out = tmp_path / "never"
    code = main(["simulate", "--build-dir", str(stock_build.out_dir), "--controller", "crawl", "--duration", "1",
                 "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "cannot crawl: knee_wheel binds" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_sideways_wheel_targets_are_reachable_and_never_inwards(paper_model):
    """A point on the KFE axis has two DoF: with its height kept, a wheel reaches outwards (the HAA rolls, the
    thigh reaches less far fore-aft) and not inwards; every target is then met exactly by the IK."""
    from kneedesign.gaits.crawl import wheel_centre_m

    p = load_gait("crawl")
    geo = crawl_geometry(paper_model)
    s_c, _ = foot_contact_angle_rad(geo, p.foot_press_m)
    side = np.sign(geo.lateral_m)
    nominal = wheel_centre_m(geo, p, np.zeros((1, 4)), np.zeros((1, 4)))[0]
    for out_m in (0.005, 0.014, -0.03):
        c = wheel_centre_m(geo, p, np.zeros((1, 4)), out_m * side[None, :])
        q = joint_targets(geo, c, s_c[None, :])
        np.testing.assert_allclose(forward(geo.chain, q, geo.wheel_m), c, atol=1e-9)
        np.testing.assert_allclose(c[0, :, 2], nominal[:, 2], atol=1e-12)          # the height is kept
        outward = side * (c[0, :, 1] - nominal[:, 1])
        if out_m > 0:
            np.testing.assert_allclose(outward, out_m, atol=1e-12)
            assert np.all(np.abs(q[0, :, 0]) > 0.05)                                  # the HAA rolls the leg
        else:
            assert np.all(outward > -0.003)                                           # ~2 mm is all it reaches in


def test_the_steering_reach_grows_with_the_base_height_and_bounds_the_commands(paper_model):
    """The paper design reaches 0.3 rad/s only by raising its base (at the crawl's height its wheels sweep ~2.6 cm
    a stance); commands are scaled as a whole, their direction kept, to the first limit they meet."""
    from types import SimpleNamespace

    from kneedesign.gaits.crawl import steer_height_m

    p = load_gait("crawl")
    lim = crawl_limits(paper_model, p)
    heights, inward, outward = (np.array(c) for c in lim.steer_table_m)
    assert heights[0] == p.base_height_m and heights[-1] == pytest.approx(p.steer_height_m)
    assert lim.steer_limit == "steer_height_m" and np.all(np.diff(inward + outward) > 0)
    assert lim.max_yaw_rate_rad_s >= 0.3 and lim.max_lateral_m_s >= 0.15
    # no sideways or yaw command keeps the crawl's height; a wider sweep than the top one gets the top height
    h, _, _ = steer_height_m(lim.steer_table_m, np.array([0.0, 1.0]))
    np.testing.assert_allclose(h, [p.base_height_m, p.steer_height_m])
    low = crawl_limits(paper_model, load_gait("crawl", {"steer_height_m": p.base_height_m}))
    assert low.max_yaw_rate_rad_s < 0.1 and low.steer_limit == "steer_height_m"
    # a steering height the thigh cannot reach ends the table and is named
    assert crawl_limits(paper_model, load_gait("crawl", {"steer_height_m": 0.39})).steer_limit == "reach"
    ctl = CrawlController.from_model(paper_model)
    cmd = np.array([[0.3, 0.0, 0.0], [0.0, 0.0, 0.3], [0.3, 0.2, 0.0], [0.2, 0.0, 0.5], [0.0, -0.5, -0.75]])
    c = ctl._command(SimpleNamespace(command=cmd))
    k = np.linalg.norm(c, axis=1) / np.linalg.norm(cmd, axis=1)
    np.testing.assert_allclose(c, cmd * k[:, None], atol=1e-12)                        # the direction is kept
    np.testing.assert_allclose(k[:2], 1.0)                                             # within the limits: as is
    assert np.all(k[2:] < 1.0)
    x_far, y_far = np.abs(ctl._xy).max(axis=0)
    wheel = (np.abs(c[:, 0]) + np.abs(c[:, 2]) * y_far) / lim.max_speed_m_s
    hip = (np.abs(c[:, 1]) + np.abs(c[:, 2]) * x_far) / lim.max_lateral_m_s
    yaw = np.abs(c[:, 2]) / lim.max_yaw_rate_rad_s
    speed = np.hypot(c[:, 0], c[:, 1]) / lim.max_speed_m_s
    np.testing.assert_allclose(np.maximum.reduce([speed, wheel, hip, yaw])[2:], 1.0)   # a limit binds exactly


def test_the_stance_holds_each_wheels_ground_point_while_the_base_turns(paper_model):
    """Kinematic truth of the steering: in stance each wheel's ground point (a leaning wheel's rim) moves in the
    base frame at minus its hip's sideways speed, and the shank rolls at the centre's fore-aft speed over the ground
    (the hip's plus the centre's own, from its sideways move) / r: the base turns over wheels that neither skid nor
    slide."""
    from kneedesign.gaits.crawl import ground_lateral_m, nominal_wheel_xy_m, steer_height_m

    p = load_gait("crawl")
    geo = crawl_geometry(paper_model)
    lim = crawl_limits(paper_model, p)
    s_c, side = foot_contact_angle_rad(geo, p.foot_press_m)
    xy = nominal_wheel_xy_m(geo, p)
    cmd, dt, t_st = np.array([[0.1, 0.0, 0.3]]), 1e-5, p.duty * p.period_s
    h, inward, outward = steer_height_m(lim.steer_table_m, np.abs(cmd[0, 2] * xy[:, 0]).max(keepdims=True) * t_st)
    assert p.base_height_m < h[0] < p.steer_height_m

    def at(t):
        return crawl_targets(p, geo, np.array([t]), cmd, cmd[:, 2], s_c, side, lim.max_lateral_m_s, xy, h,
                             (inward[:, None], outward[:, None]))

    t = 0.3 * p.period_s                                  # LF and RH mid-stance
    (c0, s0, st0), (c1, s1, _) = at(t), at(t + dt)
    legs = [0, 3]
    assert st0[0, legs].all()
    nominal = geo.lateral_m[None, :]
    g0 = ground_lateral_m(geo, p, c0[..., 1] - nominal, h)[0, legs]
    g1 = ground_lateral_m(geo, p, c1[..., 1] - nominal, h)[0, legs]
    np.testing.assert_allclose((g1 - g0) / dt, -(cmd[0, 2] * xy[legs, 0]), rtol=1e-3)
    np.testing.assert_allclose(c1[0, legs, 2], c0[0, legs, 2], atol=1e-12)            # the height is kept
    v_centre = cmd[0, 0] - cmd[0, 2] * xy[legs, 1] + (c1[0, legs, 0] - c0[0, legs, 0]) / dt
    np.testing.assert_allclose((s1 - s0)[0, legs] / dt * geo.wheel_radius_m, v_centre, rtol=1e-3)
    assert np.any(np.abs(c1[0, legs, 0] - c0[0, legs, 0]) / dt > 0.01)                 # the fore-aft part matters


def test_the_crawl_turns_and_crawls_sideways_at_the_command_without_base_contact(paper_build, paper_model):
    """Before steering the crawl clipped yaw to 0.02 rad/s and vy to 0.014 m/s (its wheels' reach at its height).
    (0, 0, 0.3), (0.2, 0, 0.3) and (0, 0.1, 0) lie within the limits (not scaled). The yaw rate is closed-loop (the
    heading hold tracks the integral of the command): over 3 s it misses the command by the change of the heading
    error, at most the command filter's lag (0.3 s x 0.3 rad/s = 0.09 rad, 10 % over 3 s) plus the hold's settling:
    80-125 %. The sideways speed is open-loop (the ground points' sweep): 80-125 % for the rolling of a leaning wheel
    that its rim profile does not match exactly. Scored from 2 s (1 s settle, 0.5 s start, the filter's rise)."""
    from kneedesign.gaits import yaw_of
    from kneedesign.sim.control import make_controller
    from kneedesign.sim.postures import load_postures

    crawl = load_postures(paper_build.out_dir, paper_model)["crawl"]
    commands = [(0.0, 0.0, 0.3), (0.2, 0.0, 0.3), (0.0, 0.1, 0.0)]
    cases = [Case(name=str(c), posture=crawl, command=c, settle_s=1.0) for c in commands]
    results = run_cases(paper_model, cases, duration_s=5.0, controller=make_controller("crawl"), nthread=2,
                        keep_trace=True, sample_hz=50.0)
    for cmd, r in zip(commands, results):
        m, tr = r.metrics(), r.trace
        assert m["status"] == "ok" and not m["base_contact"] and not m["tumbled"], m
        s = tr.t_s >= 2.0
        t, yaw = tr.t_s[s], np.unwrap(yaw_of(tr.base_quat_wxyz))[s]
        rate = (yaw[-1] - yaw[0]) / (t[-1] - t[0])
        v = np.diff(tr.base_pos_m[s, :2], axis=0) / np.diff(t)[:, None]
        vx = np.mean(np.cos(yaw[:-1]) * v[:, 0] + np.sin(yaw[:-1]) * v[:, 1])
        vy = np.mean(-np.sin(yaw[:-1]) * v[:, 0] + np.cos(yaw[:-1]) * v[:, 1])
        if cmd[2]:
            assert 0.8 * cmd[2] <= rate <= 1.25 * cmd[2], (cmd, rate)
        else:
            assert 0.8 * cmd[1] <= vy <= 1.25 * cmd[1] and abs(rate) < 0.03, (cmd, vy, rate)
        if cmd[0]:
            assert vx > 0.8 * cmd[0], (cmd, vx)                                       # still crawls forward
        assert np.median(tr.base_pos_m[s, 2]) > 0.18                                   # on its steering height

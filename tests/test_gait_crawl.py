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


def test_sideways_and_yaw_commands_are_clipped_to_the_clearance_limited_sweep(paper_model):
    lim = crawl_limits(paper_model)
    # the paper design sweeps its wheels a few mm outwards before the KFE drives near the ground
    assert 0.005 < lim.max_lateral_m_s < 0.05 and 0.0 < lim.max_yaw_rate_rad_s < 0.1
    ctl = CrawlController.from_model(paper_model)

    class Obs:
        command = np.array([[0.2, 0.15, 0.0], [0.2, 0.0, 0.5], [0.0, -0.5, -0.75]])

    c = ctl._command(Obs)
    np.testing.assert_allclose(np.abs(c[:, 1]), [lim.max_lateral_m_s, 0.0, lim.max_lateral_m_s])
    np.testing.assert_allclose(c[:, 2], [0.0, lim.max_yaw_rate_rad_s, -lim.max_yaw_rate_rad_s])
    assert np.all(np.hypot(c[:, 0], c[:, 1]) <= lim.max_speed_m_s + 1e-12)


def test_sideways_and_yaw_commands_crawl_without_base_contact(paper_build, paper_model):
    """Under any vy or yaw command the crawl touched its base 0.02-0.04 s after the start (the inward sweep was out
    of reach: the IK rolled the leg 17 deg). Now it moves the commanded way, clipped, on knees, for 2 s."""
    from kneedesign.sim.control import make_controller
    from kneedesign.sim.postures import load_postures

    crawl = load_postures(paper_build.out_dir, paper_model)["crawl"]
    cases = [Case(name=str(c), posture=crawl, command=c, settle_s=1.0) for c in [(0.2, 0.15, 0.0), (0.2, 0.0, 0.5)]]
    results = run_cases(paper_model, cases, duration_s=2.0, controller=make_controller("crawl"), nthread=2,
                        keep_trace=True)
    for r in results:
        m = r.metrics()
        assert m["status"] == "ok" and not m["base_contact"] and not m["tumbled"], m
        assert not r.trace.base_contact.any()
        assert m["progress_m_s"] > 0.1                                                # still crawls forward
    lateral, turning = (r.trace for r in results)
    assert lateral.base_pos_m[-1, 1] - lateral.base_pos_m[0, 1] > 0.01                # vy > 0: to the left
    yaw = 2 * np.arctan2(turning.base_quat_wxyz[:, 3], turning.base_quat_wxyz[:, 0])
    assert yaw[-1] - yaw[0] > np.radians(1.0)                                         # yaw > 0: to the left

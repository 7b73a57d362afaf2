"""The creep: one leg in swing at a time, the CoM inside the support triangle whenever a foot is up.

The plan tests check the planned foot targets and the weight shares (pure functions, exact); the simulation
test runs the creep through the engine on flat ground at its rated speed and checks every physics step.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import pytest

from gait_loop import acceptance_cases
from kneedesign.gaits import LegChain, shank_point_m
from kneedesign.gaits.creep import (CreepController, creep_foot_targets, creep_plan, inset_nearest,
                                    stand_com_xy_m, static_shares)
from kneedesign.gaits.params import load_gait
from kneedesign.gaits.trot import gait_geometry


def _edge_distances(tri: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(N, 3) signed distances [m] of points c (N, 2) from the edges of triangles tri (N, 3, 2), + inside."""
    out = []
    for i in range(3):
        a, b, o = tri[:, i], tri[:, (i + 1) % 3], tri[:, (i + 2) % 3]
        e = (b - a) / np.linalg.norm(b - a, axis=1, keepdims=True)
        n = np.stack([-e[:, 1], e[:, 0]], axis=1)
        n *= np.sign(np.einsum("ni,ni->n", o - a, n))[:, None]
        out.append(np.einsum("ni,ni->n", c - a, n))
    return np.stack(out, axis=1)


@pytest.mark.parametrize("command", [[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.03, 0.02, 0.05]])
def test_creep_plan_keeps_three_feet_down_and_the_com_inside_their_triangle(stock_build, command):
    m = mujoco.MjModel.from_xml_path(str(stock_build.out_dir / "mjcf" / "scene.xml"))
    p = load_gait("creep")
    geo = gait_geometry(LegChain.from_model(m), shank_point_m(m, "foot"))
    com = stand_com_xy_m(m)
    t = np.arange(0.0, 2.0 * p.period_s, 0.005)
    cmd = np.tile(command, (len(t), 1))
    feet, stance = creep_foot_targets(p, geo, com, t, cmd, cmd[:, 2])
    assert stance.sum(axis=1).min() == 3 and stance.sum(axis=1).max() == 4     # one leg up at a time
    assert (~stance).any(axis=0).all()                                        # every leg swings
    up = stance.sum(axis=1) == 3
    tri = np.stack([feet[i, stance[i], :2] for i in np.flatnonzero(up)])      # (N, 3, 2)
    d = _edge_distances(tri, np.broadcast_to(com, (len(tri), 2)))
    # margin_m inside the long edge (the diagonal of the swing leg's neighbours), and inside the other two
    assert np.isclose(d, p.margin_m, rtol=0.0, atol=1e-9).any(axis=1).all()
    assert d.min() > 0.05, d.min()


def test_static_shares_hold_the_com_on_three_and_four_feet():
    feet = np.array([[[0.3, 0.2], [0.3, -0.2], [-0.3, 0.2], [-0.3, -0.2]]] * 2)
    stance = np.array([[True, True, False, True], [True, True, True, True]])
    com = np.array([0.05, -0.02])
    f = static_shares(feet, stance, com)
    np.testing.assert_allclose(f.sum(axis=1), 1.0, atol=1e-9)
    np.testing.assert_allclose(np.einsum("bl,bli->bi", f, feet), np.tile(com, (2, 1)), atol=1e-6)
    assert f[0, 2] == 0.0 and (f[stance] > 0).all()


def test_inset_nearest_keeps_the_margin_and_leaves_inside_points_alone():
    rng = np.random.default_rng(4)
    tri = rng.uniform(-0.5, 0.5, (200, 3, 2))
    c = np.array([0.02, -0.01])
    d_in = _edge_distances(tri, np.broadcast_to(c, (200, 2)))
    u, w = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    r_in = np.abs(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0]) / \
        np.linalg.norm(tri - np.roll(tri, -1, axis=1), axis=2).sum(axis=1)          # inradius = 2 area / perimeter
    ok = r_in > 0.05
    got = inset_nearest(tri, c, 0.04)
    d = _edge_distances(tri[ok], got[ok])
    assert d.min() >= 0.04 - 1e-9                                                    # inside by the margin
    inside = ok & (d_in.min(axis=1) >= 0.04)
    np.testing.assert_allclose(got[inside], np.broadcast_to(c, (inside.sum(), 2)), atol=1e-12)
    # outside: the nearest such point lies on the inset boundary (one edge exactly at the margin)
    out = ok & ~inside
    assert np.isclose(_edge_distances(tri[out], got[out]), 0.04, atol=1e-9).any(axis=1).all()


def test_creep_plan_is_continuous_and_still_while_a_foot_is_up(stock_build):
    m = mujoco.MjModel.from_xml_path(str(stock_build.out_dir / "mjcf" / "scene.xml"))
    p = load_gait("creep")
    geo = gait_geometry(LegChain.from_model(m), shank_point_m(m, "foot"))
    com = stand_com_xy_m(m)
    dt = 0.002
    t = np.arange(0.0, 3.0 * p.period_s, dt)
    cmd = np.tile([p.rated_speed_m_s, 0.0, 0.0], (len(t), 1))
    start = np.array([[0.09, 0.0], [0.09, 0.0], [-0.09, 0.0], [-0.09, 0.0]])
    feet, stance = creep_foot_targets(p, geo, com, t, cmd, cmd[:, 2], start_offset_m=start)
    # no jumps: the fastest target moves at a few tenths of a m/s (a swing), never a step
    assert np.abs(np.diff(feet, axis=0)).max() / dt < 1.0
    # while a foot is up the three stance feet and the body keep still relative to each other
    up = stance.sum(axis=1) == 3
    both = up[1:] & up[:-1] & (stance[1:] == stance[:-1]).all(axis=1)
    moved = np.abs(np.diff(feet, axis=0))[both][np.broadcast_to(stance[1:][both][..., None],
                                                                (both.sum(), 4, 3))]
    assert moved.max() < 1e-12
    # after the warm-up cycle the pattern repeats every period, and each swing carries its foot one stride v T
    n = round(p.period_s / dt)
    steady = slice(n, 2 * n)
    np.testing.assert_allclose(feet[n:2 * n], feet[2 * n:3 * n], atol=1e-9)
    for leg in range(4):
        up = np.flatnonzero(~stance[steady, leg]) + n
        assert feet[up[-1] + 1, leg, 0] - feet[up[0] - 1, leg, 0] == pytest.approx(p.rated_speed_m_s * p.period_s,
                                                                                     rel=1e-3)


def test_creep_keeps_three_feet_down_and_a_positive_giim_on_flat_ground(stock_build):
    """Through the engine at the rated speed, every physics step after the stand: never fewer than three feet
    on the ground, GIIM (the engine's, from the ground contact forces) > 0, and one stride per cycle."""
    from kneedesign.sim.control import make_controller
    from kneedesign.sim.engine import Case, run_cases

    p = load_gait("creep")
    scene = stock_build.out_dir / "mjcf" / "scene.xml"
    v = p.rated_speed_m_s
    # the gripping floor and the heavier base were the hardest cases of a 6-case check (mu 0.6-1.25, +-5 kg)
    cases = [Case(name="grip", command=(v, 0.0, 0.0), friction=1.25, base_mass_delta_kg=5.0, settle_s=p.start_s)]
    duration = p.start_s + 2.0 * p.period_s            # the warm-up cycle and one steady cycle
    res = run_cases(scene, cases, duration_s=duration, sample_hz=500, controller=make_controller("creep"),
                    nthread=1, keep_trace=True)
    for r in res:
        assert r.status == "ok", r.reason
        tr = r.trace
        walk = tr.t_s >= p.start_s
        assert tr.foot[walk].sum(axis=1).min() >= 3, r.case.name
        assert tr.giim_rad[walk].min() > 0.0, (r.case.name, np.degrees(tr.giim_rad[walk].min()))
        assert not tr.base_contact.any()
        steady = (tr.t_s >= p.start_s + p.period_s)
        i0, i1 = np.flatnonzero(steady)[[0, -1]]
        advance = tr.com_m[i1, 0] - tr.com_m[i0, 0]
        assert advance == pytest.approx(v * p.period_s, rel=0.2), (r.case.name, advance)
    assert CreepController.CONTROL_HZ == make_controller("creep").control_hz


@pytest.mark.parametrize("index", [123, 118])
def test_creep_from_a_noisy_stand_lands_on_four_feet_and_lifts_an_unloaded_leg(paper_build, index):
    """Two robots of the acceptance that dipped below GIIM 0, through the warm-up's first (LH) swing, at every
    physics step. 123 rocked onto the LF-RH diagonal after LH's lift-off (RF's force fell to 0: GIIM -7 deg):
    the plan's footprint was the keyframe's, not where the noisy pose had landed, and LH still held ~14 % of
    the weight when it lifted. 118 landed on the RF-LH diagonal and balanced on it until the gait blended in."""
    from kneedesign.sim.control import make_controller
    from kneedesign.sim.engine import run_cases

    p = load_gait("creep")
    scene, cases = acceptance_cases(paper_build, "stand", p.rated_speed_m_s, index + 1)
    case = cases[index]
    # the first swing (LH's) starts after the cross shift and the unload of the warm-up's first quarter
    lift_s = p.start_s + p.period_s * (0.5 * p.shift_fraction * p.cross_shift_share + 0.25 * p.unload_fraction)
    (r,) = run_cases(scene, [case], duration_s=lift_s + 0.4, sample_hz=500, controller=make_controller("creep"),
                     nthread=1, keep_trace=True)
    assert r.status == "ok", r.reason
    tr = r.trace
    fz = tr.foot_force_w_n[..., 2]                                                    # (K, 4) LF RF LH RH
    weight = fz[(tr.t_s > 1.0) & (tr.t_s < p.start_s)].sum(axis=1).mean()
    landed = (tr.t_s >= case.settle_s) & (tr.t_s < 0.5 * p.start_s)
    assert fz[landed].min() > 0.1 * weight, fz[landed].min(axis=0)                    # the four feet carry it
    before = np.flatnonzero(tr.t_s < lift_s - 0.005)[-1]
    assert fz[before, 2] < 0.08 * weight, fz[before] / weight                         # LH unloaded when it lifts
    scored = tr.t_s >= case.settle_s
    assert tr.giim_rad[scored].min() > 0.0, np.degrees(tr.giim_rad[scored].min())


def test_contact_compliance_does_not_depend_on_the_case_model_it_is_measured_on(paper_build):
    """A lane's creep is built from its first case's model, so the compliance must be the same for every case of
    the design: on the case's own slope and friction the stand slid at mu 0.3 from 20 deg and the figure moved
    10-fold (2.5e-6 ... 3.0e-5), which made a case's run depend on its batch mates; and the shipped bracket's
    figure lies on a rounding edge, where the +-5 kg base gave 3.0e-5 or 3.1e-5."""
    import math

    from kneedesign.gaits.creep import contact_compliance_m_n

    base = mujoco.MjModel.from_xml_path(str(paper_build.out_dir / "mjcf" / "scene.xml"))
    base.opt.cone, base.opt.impratio = mujoco.mjtCone.mjCONE_ELLIPTIC, 100.0   # the engine's case models
    values = set()
    for slope_deg, mu, dm in ((0, 1.0, 0), (20, 0.3, 0), (40, 0.3, 5), (40, 1.25, -5), (0, 1.0, 5), (0, 1.0, -5)):
        m = copy.copy(base)
        s = math.radians(slope_deg)
        m.opt.gravity[:] = 9.81 * np.array([-math.sin(s), 0.0, -math.cos(s)])
        m.geom_friction[:, 0] = mu
        m.body_inertia[1] *= (m.body_mass[1] + dm) / m.body_mass[1]  # as the engine's case models scale the base
        m.body_mass[1] += dm
        mujoco.mj_setConst(m, mujoco.MjData(m))
        values.add(contact_compliance_m_n(m))
    assert len(values) == 1 and 1e-6 < values.pop() < 1e-4

"""Clearance engine on a synthetic two-link case with closed-form collision angles.

A moving box ``link`` (x in [0, l], y in [-t, t]) folds about the z axis through the origin between two
static slabs: ``floor`` (y <= -e1) and ``roof`` (y >= e2). Its far corner (l, -+t) touches them at

    theta_lo = phi - asin(e1 / R),   theta_hi = asin(e2 / R) - phi,   R = hypot(l, t),  phi = atan2(t, l).

A ``hub`` box abuts the link's end face at x = 0 (a mounting interface: touching at nominal, and
overlapping as soon as the link turns either way).
"""

from __future__ import annotations

import math

import fcl
import numpy as np
import pytest
import trimesh

from kneedesign.clearance.bodies import box_body, cylinder_body, mesh_body, sphere_body
from kneedesign.clearance.sweep import RevoluteSweep, Tolerances

L, T, W = 0.3, 0.02, 0.05  # link length, half thickness, half depth [m]


def _pose(xyz) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, 3] = xyz
    return pose


def _closed_form(e1: float, e2: float) -> tuple[float, float]:
    r, phi = math.hypot(L, T), math.atan2(T, L)
    return phi - math.asin(e1 / r), math.asin(e2 / r) - phi


def _slabs(e1: float, e2: float):
    floor = (box_body("floor", (2.0, 1.0, 2 * W)), _pose((0.0, -e1 - 0.5, 0.0)))
    roof = (box_body("roof", (2.0, 1.0, 2 * W)), _pose((0.0, e2 + 0.5, 0.0)))
    hub = (box_body("hub", (0.1, 2 * T, 2 * W)), _pose((-0.05, 0.0, 0.0)))
    return [floor, roof, hub]


def _link_box():
    return box_body("link", (L, 2 * T, 2 * W))


def _link_mesh():
    """The same link as a non-convex mesh: two abutting halves, each given as a convex piece."""
    halves = [trimesh.creation.box((L / 2, 2 * T, 2 * W)) for _ in range(2)]
    halves[0].apply_translation((-L / 4, 0, 0))
    halves[1].apply_translation((L / 4, 0, 0))
    mesh = trimesh.util.concatenate(halves)
    return mesh_body("link", mesh, pieces=halves)


def _sweep(link, e1, e2, q_ref=0.0):
    # link pose given at q_ref: rotate the q=0 pose by q_ref about z
    c, s = math.cos(q_ref), math.sin(q_ref)
    pose = np.eye(4)
    pose[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    pose[:3, 3] = pose[:3, :3] @ np.array([L / 2, 0, 0])
    return RevoluteSweep([(link, pose)], _slabs(e1, e2), (0, 0, 0), (0, 0, 1), q_ref_rad=q_ref)


@pytest.mark.parametrize("make_link", [_link_box, _link_mesh], ids=["box", "mesh"])
@pytest.mark.parametrize("e1,e2", [(0.1, 0.15), (0.03, 0.25), (0.2, 0.05)])
def test_free_range_matches_closed_form(make_link, e1, e2):
    sweep = _sweep(make_link(), e1, e2)
    mounting, colliding = sweep.split_contacts(0.0)
    assert mounting == [("link", "hub")]
    assert colliding == []
    rng = sweep.free_range(0.0, -math.pi, math.pi, exclude=mounting)
    lo, hi = _closed_form(e1, e2)
    assert rng.lo_rad == pytest.approx(lo, abs=0.01)
    assert rng.hi_rad == pytest.approx(hi, abs=0.01)
    # ends are conservative: the reported end is free, the hit beyond it is within tolerance
    assert rng.lo_rad >= lo - 1e-6 and rng.hi_rad <= hi + 1e-6
    assert rng.lo_pair == ("link", "floor") and rng.hi_pair == ("link", "roof")
    assert sweep.colliding_at(rng.hi_hit_rad, exclude=mounting) == [("link", "roof")]
    assert sweep.colliding_at(rng.hi_rad, exclude=mounting) == []


def test_mounting_pair_limits_the_range_unless_excluded():
    sweep = _sweep(_link_box(), 0.1, 0.15)
    rng = sweep.free_range(0.0, -math.pi, math.pi)
    assert rng.hi_pair == ("link", "hub") and rng.lo_pair == ("link", "hub")
    assert rng.hi_rad - rng.lo_rad < 0.01


def test_nominal_reference_angle_does_not_change_the_answer():
    """Poses given at another reference angle (the folded pose) give the same range."""
    e1, e2 = 0.1, 0.15
    sweep = _sweep(_link_box(), e1, e2, q_ref=0.2)
    rng = sweep.free_range(0.0, -math.pi, math.pi, exclude=[("link", "hub")])
    lo, hi = _closed_form(e1, e2)
    assert (rng.lo_rad, rng.hi_rad) == pytest.approx((lo, hi), abs=0.01)


def test_deep_overlap_at_nominal_is_a_collision_not_a_mounting():
    link = _link_box()
    intruder = (box_body("intruder", (0.05, 0.05, 0.05)), _pose((0.15, 0.03, 0.0)))  # 15 mm into the link
    sweep = RevoluteSweep([(link, _pose((L / 2, 0, 0)))], [intruder], (0, 0, 0), (0, 0, 1))
    mounting, colliding = sweep.split_contacts(0.0)
    assert mounting == [] and colliding == [("link", "intruder")]
    rng = sweep.free_range(0.0, -1.0, 1.0)
    assert rng.lo_rad == rng.hi_rad == 0.0


def test_nothing_in_reach_gives_the_sweep_limits_and_is_not_dense():
    link = _link_box()
    far = (sphere_body("far", 0.05), _pose((0.0, 0.0, 1.0)))  # above the link's swept disc
    ring = (cylinder_body("ring", 0.05, 0.02), _pose((0.45, 0.0, 0.0)))  # just outside the swept radius
    sweep = RevoluteSweep([(link, _pose((L / 2, 0, 0)))], [far, ring], (0, 0, 0), (0, 0, 1))
    rng = sweep.free_range(0.5, -math.pi, math.pi)
    assert (rng.lo_rad, rng.hi_rad, rng.lo_pair, rng.hi_pair) == (-math.pi, math.pi, None, None)
    # bounding-volume culling: the sphere of 'far' never meets the link; the ring is stepped past
    dense = 2 * math.pi / 0.01
    assert sweep.stats["collide"] < dense / 10


def test_min_clearance_matches_closed_form():
    e1, e2 = 0.1, 0.15
    for make_link in (_link_box, _link_mesh):
        sweep = _sweep(make_link(), e1, e2)
        q_lo, q_hi = -0.2, 0.3
        got = sweep.min_clearance(q_lo, q_hi, exclude=[("link", "hub")])
        qs = np.linspace(q_lo, q_hi, 5001)
        corners = np.array([[0, -T], [0, T], [L, -T], [L, T]])
        y = corners[:, 0:1] * np.sin(qs) + corners[:, 1:2] * np.cos(qs)  # (4, n)
        floor_gap, roof_gap = e1 + y.min(axis=0), e2 - y.max(axis=0)
        truth = min(floor_gap.min(), roof_gap.min())
        assert got.distance_m == pytest.approx(truth, abs=max(2e-4, 0.02 * truth))
        assert got.pair == ("link", "floor")
        assert got.angle_rad == pytest.approx(q_lo, abs=0.02)


def test_clearance_at_agrees_with_direct_fcl():
    sweep = _sweep(_link_mesh(), 0.1, 0.15)
    for q in (-0.25, 0.0, 0.4):
        got = sweep.clearance_at(q, exclude=[("link", "hub")])
        pose = sweep.pose(0, q)
        link = fcl.CollisionObject(fcl.Box(L, 2 * T, 2 * W), fcl.Transform(pose[:3, :3], pose[:3, 3]))
        direct = []
        for body, p in _slabs(0.1, 0.15)[:2]:
            o = fcl.CollisionObject(body.exact, fcl.Transform(p[:3, :3], p[:3, 3]))
            direct.append(fcl.distance(link, o, fcl.DistanceRequest(), fcl.DistanceResult()))
        assert got.distance_m == pytest.approx(min(direct), abs=1e-6)


def test_tolerance_is_respected_when_coarser():
    sweep = RevoluteSweep(
        [(_link_box(), _pose((L / 2, 0, 0)))], _slabs(0.1, 0.15), (0, 0, 0), (0, 0, 1),
        tolerances=Tolerances(angle_tol_rad=0.05),
    )
    rng = sweep.free_range(0.0, -math.pi, math.pi, exclude=[("link", "hub")])
    lo, hi = _closed_form(0.1, 0.15)
    assert rng.lo_rad == pytest.approx(lo, abs=0.05) and rng.hi_rad == pytest.approx(hi, abs=0.05)

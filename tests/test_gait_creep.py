"""The creep's plan: one leg in swing at a time, and the CoM inside the support triangle whenever a foot is up.

These check the planned foot targets and the weight shares (pure functions, exact), not a simulation: in the
minimal stepping loop the creep does not yet keep three feet down at every instant (see the gaits notes).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from kneedesign.gaits import LegChain, shank_point_m
from kneedesign.gaits.creep import creep_foot_targets, stand_com_xy_m, static_shares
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

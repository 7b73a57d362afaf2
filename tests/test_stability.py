"""Analytic and cross-checked truths of the GIIM / GIAM / reward margins (kneedesign.stability)."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from kneedesign.errors import ParameterError
from kneedesign.stability import Margins, margins, margins_batch, pad_contacts

G = 9.81


def rectangle(half_length_m, half_width_m):
    return np.array([[sx * half_length_m, sy * half_width_m, 0.0] for sx in (1, -1) for sy in (1, -1)])


def slope_gia(alpha_rad):
    """Gravity in a slope frame whose downhill direction is +x (slope about y)."""
    return G * np.array([np.sin(alpha_rad), 0.0, -np.cos(alpha_rad)])


L, W, H = 0.45, 0.30, 0.50
COM = np.array([0.0, 0.0, H])


def lateral(alpha):
    return np.arcsin(W * np.cos(alpha) / np.hypot(H, W))


@pytest.mark.parametrize("alpha_deg", [0.0, 10.0, 20.0, 30.0])
def test_rectangle_on_slope_matches_closed_form(alpha_deg):
    a = np.radians(alpha_deg)
    m = margins(rectangle(L, W), COM, slope_gia(a))
    down, up = np.arctan(L / H) - a, np.arctan(L / H) + a
    assert m.giim == pytest.approx(min(down, lateral(a)), abs=1e-12)
    # The reward sees all four faces: downhill, uphill and both lateral ones.
    assert m.reward == pytest.approx(down + up + 2 * lateral(a), abs=1e-12)


def test_rectangle_downhill_face_limits_when_narrow_base_is_long():
    # Long, narrow-in-x stance: the downhill face is the critical one and equals atan(L/h) - alpha.
    a = np.radians(15.0)
    m = margins(rectangle(0.2, 0.6), COM, slope_gia(a))
    assert m.giim == pytest.approx(np.arctan(0.2 / H) - a, abs=1e-12)


def test_rectangle_lateral_face_limits_when_base_is_narrow():
    a = np.radians(5.0)
    w = 0.1
    m = margins(rectangle(0.6, w), COM, slope_gia(a))
    assert m.giim == pytest.approx(np.arcsin(w * np.cos(a) / np.hypot(H, w)), abs=1e-12)


@pytest.mark.parametrize("alpha_deg", [0.0, 12.0, 25.0])
def test_giam_of_rectangle_on_slope(alpha_deg):
    a = np.radians(alpha_deg)
    m = margins(rectangle(L, W), COM, slope_gia(a))
    down = G * np.sin(np.arctan(L / H) - a)  # = G (L cos a - H sin a) / sqrt(H^2 + L^2)
    side = G * W * np.cos(a) / np.hypot(H, W)
    assert m.giam == pytest.approx(min(down, side), abs=1e-12)


def test_accelerating_body_reduces_rear_margin_and_tips_at_g_l_over_h():
    contacts = rectangle(0.3, 0.5)  # wide: the rear face is critical
    a_x = 3.0
    gia = np.array([0.0, 0.0, -G]) - np.array([a_x, 0.0, 0.0])  # a_gi = g - a_com
    m = margins(contacts, np.array([0.0, 0.0, H]), gia)
    assert m.giim == pytest.approx(np.arctan(0.3 / H) - np.arctan(a_x / G), abs=1e-12)
    assert m.giam == pytest.approx(np.linalg.norm(gia) * np.sin(np.arctan(0.3 / H) - np.arctan(a_x / G)), abs=1e-12)
    # Acceleration limit: the rear face reaches zero at a_x = g L / h.
    gia_lim = np.array([-G * 0.3 / H, 0.0, -G])
    assert margins(contacts, np.array([0.0, 0.0, H]), gia_lim).giim == pytest.approx(0.0, abs=1e-12)


def test_shuffled_and_duplicated_contacts_give_the_same_margins():
    rng = np.random.default_rng(3)
    base = rectangle(L, W)
    gia = slope_gia(np.radians(17.0)) + np.array([0.3, -0.8, 0.2])
    ref = margins(base, COM, gia)
    exact_dups = np.vstack([base, base[[0, 2]]])
    jitter = base + rng.uniform(-0.4e-3, 0.4e-3, base.shape) / np.sqrt(3)
    for pts in (exact_dups, np.vstack([base, jitter])):
        pts = pts[rng.permutation(len(pts))]
        m = margins(pts, COM, gia)
        assert m.giim == pytest.approx(ref.giim, abs=2e-3)
        assert m.giam == pytest.approx(ref.giam, abs=2e-2)
        # Merged duplicates must not add faces: the reward stays a 4-face sum.
        assert m.reward == pytest.approx(ref.reward, abs=8e-3)
    exact = margins(exact_dups[rng.permutation(len(exact_dups))], COM, gia)
    assert (exact.giim, exact.giam, exact.reward) == pytest.approx((ref.giim, ref.giam, ref.reward), abs=1e-12)


def test_interior_and_edge_knee_contacts_change_nothing():
    gia = slope_gia(np.radians(22.0))
    ref = margins(rectangle(L, W), COM, gia)
    knees = np.array([[0.2, 0.1, 0.0], [-0.1, -0.2, 0.0], [0.0, 0.0, 0.0],  # interior
                      [0.0, W, 0.0], [L, 0.1, 0.0]])                          # on hull edges
    m = margins(np.vstack([knees, rectangle(L, W)]), COM, gia)
    assert (m.giim, m.giam, m.reward) == pytest.approx((ref.giim, ref.giam, ref.reward), abs=1e-12)


def test_lower_knees_outside_the_feet_raise_the_margin():
    # The paper's claim in miniature: extra support points outside the foot polygon widen it.
    gia = slope_gia(np.radians(25.0))
    feet = margins(rectangle(0.3, W), COM, gia)
    knees = margins(np.vstack([rectangle(0.3, W), rectangle(0.5, 0.2)]), COM, gia)
    assert knees.giim > feet.giim


def test_two_contacts_give_faces_ab_and_ba():
    beta = np.radians(7.0)
    contacts = np.array([[-L, 0.0, 0.0], [L, 0.0, 0.0]])
    gia = G * np.array([0.0, np.sin(beta), -np.cos(beta)])
    m = margins(contacts, COM, gia)
    assert m.giim == pytest.approx(-beta, abs=1e-12)
    assert m.reward == pytest.approx(0.0, abs=1e-12)  # beta + (-beta)
    assert m.giam == pytest.approx(-G * np.sin(beta), abs=1e-12)
    # Collinear contacts: the middle one is dropped, same two faces.
    m3 = margins(np.vstack([contacts, [[0.1, 0.0, 0.0]]]), COM, gia)
    assert (m3.giim, m3.giam, m3.reward) == pytest.approx((m.giim, m.giam, m.reward), abs=1e-12)


def test_tipping_case_has_negative_giim():
    a = np.arctan(L / H) + np.radians(5.0)
    m = margins(rectangle(L, W), COM, slope_gia(a))
    assert m.giim == pytest.approx(-np.radians(5.0), abs=1e-12)
    assert m.giam < 0.0
    # CoG beyond the support polygon on flat ground also tips.
    m_out = margins(rectangle(L, W), np.array([L + 0.1, 0.0, H]), np.array([0.0, 0.0, -G]))
    assert m_out.giim == pytest.approx(-np.arctan(0.1 / H), abs=1e-12)


@pytest.mark.parametrize("contacts", [np.zeros((0, 3)), np.array([[0.1, 0.2, 0.0]]),
                                      np.array([[0.1, 0.2, 0.0], [0.1, 0.2, 0.0005]])])
def test_fewer_than_two_contacts_are_degenerate(contacts):
    m = margins(contacts, COM, slope_gia(0.2))
    assert (m.giim, m.reward, m.giam) == pytest.approx((-np.pi / 2, -np.pi / 2, -G))


def test_zero_gia_is_degenerate():
    m = margins(rectangle(L, W), COM, np.zeros(3))
    assert (m.giim, m.reward, m.giam) == (-np.pi / 2, -np.pi / 2, 0.0)


def test_margins_are_invariant_under_a_rigid_rotation_of_everything():
    rng = np.random.default_rng(0)
    pts = np.vstack([rectangle(L, W), [[0.5, 0.1, 0.05]]])
    gia = slope_gia(np.radians(14.0)) + [0.5, 0.7, 0.0]
    ref = margins(pts, COM, gia)
    for rot in Rotation.random(5, random_state=rng):
        m = margins(rot.apply(pts), rot.apply(COM), rot.apply(gia))
        assert (m.giim, m.giam, m.reward) == pytest.approx((ref.giim, ref.giam, ref.reward), abs=1e-10)


def test_bad_shapes_raise_parameter_error():
    with pytest.raises(ParameterError):
        margins(rectangle(L, W), np.zeros(2), np.zeros(3))
    with pytest.raises(ParameterError):
        margins_batch(rectangle(L, W), COM, slope_gia(0.0))


def random_sets(rng, count):
    """Random contact sets with 0-10 contacts, including duplicates, collinear and stacked points."""
    sets, coms, gias = [], [], []
    for t in range(count):
        n = int(rng.integers(0, 11))
        pts = rng.uniform(-0.5, 0.5, (n, 3)) * [1.0, 1.0, 0.1]
        kind = t % 5
        if kind == 1 and n >= 2:
            pts[: n // 2] = pts[n // 2 : 2 * (n // 2)] + rng.uniform(-3e-4, 3e-4, (n // 2, 3))  # duplicates
        elif kind == 2 and n >= 3:
            s = rng.uniform(-1, 1, n)
            pts = np.outer(s, rng.normal(size=3)) * [1, 1, 0.05]  # collinear
        elif kind == 3 and n >= 2:
            pts[0] = pts[1] + [0.0, 0.0, -0.05]  # stacked along gravity
        sets.append(pts)
        coms.append(rng.uniform(-0.2, 0.2, 3) + [0, 0, 0.4])
        gias.append([0.0, 0.0, -G] + rng.normal(scale=3.0, size=3))
    return sets, np.array(coms), np.array(gias)


def test_batched_equals_per_sample():
    rng = np.random.default_rng(42)
    sets, coms, gias = random_sets(rng, 2000)
    padded = pad_contacts(sets, n_max=12)
    # Scatter the padding among the rows: order of rows must not matter.
    for t in range(len(padded)):
        padded[t] = padded[t][rng.permutation(12)]
    batch = margins_batch(padded, coms, gias)
    single = [margins(s, c, g) for s, c, g in zip(sets, coms, gias)]
    for name in ("giim", "giam", "reward"):
        np.testing.assert_allclose(getattr(batch, name), [getattr(m, name) for m in single], atol=1e-9, err_msg=name)
    # The set actually exercised all branches.
    assert np.sum(batch.giim == -np.pi / 2) > 10 and np.sum(batch.giim > 0) > 10 and np.sum(batch.giim < -0.01) > 10


def test_where_the_padding_rows_sit_changes_no_bit():
    """Sets padded at the end (the contact sensors' layout, which margins_batch takes without reordering) and
    the same sets with their padding scattered among the rows give the same margins to the bit."""
    rng = np.random.default_rng(7)
    sets, coms, gias = random_sets(rng, 500)
    padded = pad_contacts(sets, n_max=12)
    scattered = np.full_like(padded, np.nan)
    for t, c in enumerate(sets):  # the contacts in their order, at random rows
        scattered[t, np.sort(rng.choice(12, size=len(c), replace=False))] = c
    assert not np.array_equal(np.isnan(scattered), np.isnan(padded))
    a, b = margins_batch(padded, coms, gias), margins_batch(scattered, coms, gias)
    for name in ("giim", "giam", "reward"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_batch_handles_all_padding_and_returns_arrays():
    m = margins_batch(np.full((3, 4, 3), np.nan), np.zeros((3, 3)), np.tile([0.0, 0.0, -G], (3, 1)))
    assert isinstance(m, Margins) and m.giim.shape == (3,)
    np.testing.assert_array_equal(m.giim, -np.pi / 2)
    np.testing.assert_allclose(m.giam, -G)

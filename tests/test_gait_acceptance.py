"""The acceptance script's per-robot values (benchmarks/gait_acceptance.py) on synthetic traces with known answers."""

import importlib
import math
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def acc():
    sys.path.insert(0, str(BENCH))
    try:
        yield importlib.import_module("gait_acceptance")
    finally:
        sys.path.remove(str(BENCH))


def _trace(heading_rad: float, yaw_drift_rad: float, speed_m_s: float, sideways_m_s: float = 0.0):
    t = np.arange(0.0, 10.0 + 1e-9, 0.02)
    yaw = heading_rad + yaw_drift_rad * t / t[-1]
    quat = np.stack([np.cos(yaw / 2), 0 * t, 0 * t, np.sin(yaw / 2)], axis=1)   # about z
    fwd = np.array([math.cos(heading_rad), math.sin(heading_rad), 0.0])
    left = np.array([-math.sin(heading_rad), math.cos(heading_rad), 0.0])
    com = np.outer(t, speed_m_s * fwd + sideways_m_s * left) + [0.0, 0.0, 0.1]
    giim = np.where(np.arange(len(t)) % 4 == 0, -0.1, 0.2)
    return SimpleNamespace(t_s=t, base_quat_wxyz=quat, com_m=com, giim_rad=giim)


def test_speed_is_along_the_initial_heading_and_heading_error_is_the_yaw_turned(acc):
    tr = _trace(heading_rad=2.5, yaw_drift_rad=math.radians(-7.0), speed_m_s=0.27, sideways_m_s=0.05)
    res = SimpleNamespace(base_contact=False, tumbled=False, giim_mean_per_s=0.1, progress_uphill_m=1.0)
    v = acc.robot_values(tr, res, 0.3)
    # the yaw at the first scored sample (0.5 s) is the reference; sideways motion does not count as speed
    # the start heading is the reference; sideways motion does not count as speed
    assert v["speed_m_s"] == pytest.approx(0.27, abs=1e-9)
    assert v["heading_err_deg"] == pytest.approx(7.0, abs=1e-6)
    assert v["heading_err_final_deg"] == pytest.approx(7.0, abs=1e-6)
    assert v["heading_err_from_settle_deg"] == pytest.approx(7.0 * 9.5 / 10.0, abs=1e-6)
    assert v["giim_neg_frac"] == pytest.approx(0.25, abs=0.01)
    assert v["giim_min_deg"] == pytest.approx(math.degrees(-0.1))


def test_heading_error_unwraps_through_pi(acc):
    tr = _trace(heading_rad=math.pi - 0.01, yaw_drift_rad=0.05, speed_m_s=0.3)
    res = SimpleNamespace(base_contact=False, tumbled=False, giim_mean_per_s=0.0, progress_uphill_m=0.0)
    assert acc.robot_values(tr, res, 0.3)["heading_err_deg"] == pytest.approx(math.degrees(0.05), abs=1e-6)


def test_turn_values_read_the_yaw_rate_and_the_base_frame_velocity_of_a_circle(acc):
    """A base driving a circle: 0.2 m/s forward and 0.05 m/s to its left in its own frame, turning at 0.3 rad/s."""
    t = np.arange(0.0, 6.0 + 1e-9, 0.02)
    yaw = 0.7 + 0.3 * t
    vx, vy = 0.2, 0.05
    # the world velocity is the base-frame one turned by the yaw; its integral in closed form
    x = (vx * (np.sin(yaw) - np.sin(0.7)) + vy * (np.cos(yaw) - np.cos(0.7))) / 0.3
    y = (-vx * (np.cos(yaw) - np.cos(0.7)) + vy * (np.sin(yaw) - np.sin(0.7))) / 0.3
    quat = np.stack([np.cos(yaw / 2), 0 * t, 0 * t, np.sin(yaw / 2)], axis=1)
    contact = t > 5.0
    tr = SimpleNamespace(t_s=t, base_quat_wxyz=quat, base_pos_m=np.stack([x, y, 0 * t + 0.2], axis=1),
                         base_contact=contact)
    v = acc.turn_values(tr, SimpleNamespace(base_contact=True, progress_uphill_m=0.0))
    assert v["yaw_rate_rad_s"] == pytest.approx(0.3, rel=1e-9)
    # finite differences over 0.02 s chords, turned by the yaw at each chord's start: a chord's direction lags
    # that by half its turn (0.003 rad), so the speeds are right to about 0.2 x 0.003 = 6e-4 m/s
    assert v["vx_b_m_s"] == pytest.approx(vx, abs=1e-3) and v["vy_b_m_s"] == pytest.approx(vy, abs=1e-3)
    assert v["base_contact"] and v["base_contact_sample_frac"] == pytest.approx(np.mean(contact))

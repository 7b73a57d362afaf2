"""The gaits run as named controllers of the closed-loop engine (run_cases), alone and in a batch."""

from __future__ import annotations

import math

import pytest

from kneedesign.sim.control import make_controller
from kneedesign.sim.engine import Case, run_cases


def test_trot_through_the_engine_tracks_the_command_and_does_not_touch_down(stock_build):
    scene = stock_build.out_dir / "mjcf" / "scene.xml"
    cases = [Case(name="walk", command=(0.3, 0.0, 0.0), settle_s=1.0),
             Case(name="still", command=(0.0, 0.0, 0.0), settle_s=1.0)]
    res = run_cases(scene, cases, duration_s=6.0, controller=make_controller("trot"), nthread=1)
    walk, still = (r.metrics() for r in res)
    assert walk["status"] == "ok" and still["status"] == "ok"
    # facing uphill on flat ground: progress is along the robot's forward axis
    assert walk["progress_m_s"] == pytest.approx(0.3, rel=0.2), walk
    assert abs(still["progress_m_s"]) < 0.03, still
    assert not walk["base_contact"] and not still["base_contact"]
    assert walk["cmd_lin_err_m_s"] < 0.15


def test_unknown_controller_is_refused_naming_the_gaits():
    from kneedesign.errors import ParameterError

    with pytest.raises(ParameterError, match="trot"):
        make_controller("gallop")
    assert math.isfinite(make_controller("creep").control_hz)


@pytest.mark.parametrize("gait, duration_s", [("trot", 0.6), ("creep", 3.0)])  # the creep's first swing is after 0.6 s
def test_a_gait_case_gives_the_same_run_alone_and_behind_a_heavier_case(stock_build, gait, duration_s):
    """The gait's weight feed-forward uses each case's own mass, and the creep plans around each case's own
    CoM: a case is not steered by the base-mass change of the case that happens to be first in its lane
    (which it was, before bind_models)."""
    scene = stock_build.out_dir / "mjcf" / "scene.xml"
    target = Case(name="t", command=(0.2, 0.0, 0.0), base_mass_delta_kg=-4.0)
    heavy = Case(name="h", command=(0.2, 0.0, 0.0), base_mass_delta_kg=5.0)
    (alone,) = run_cases(scene, [target], duration_s=duration_s, controller=make_controller(gait), nthread=1,
                         keep_trace=True)
    behind = run_cases(scene, [heavy, target], duration_s=duration_s, controller=make_controller(gait), nthread=1,
                       keep_trace=True)
    assert alone.status == "ok" and behind[1].metrics() == alone.metrics()
    assert (behind[1].trace.qpos == alone.trace.qpos).all()
    # and the first case of the lane runs on its own mass too
    (heavy_alone,) = run_cases(scene, [heavy], duration_s=duration_s, controller=make_controller(gait), nthread=1)
    assert behind[0].metrics() == heavy_alone.metrics()

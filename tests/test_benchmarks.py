"""The public pieces the benchmarks use (engine case setups and scoring, study plan subsets) and the
benchmarks' timing rule and paper_fig7 subset."""

import importlib
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import mujoco
import mujoco.rollout
import numpy as np
import pytest

from kneedesign.sim.engine import Case, Push, case_setups, load_model, run_cases, score_rollouts
from kneedesign.sim.postures import load_postures
from kneedesign.studies.runner import run_study
from kneedesign.studies.spec import expand, load_study, parse_study

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"


@pytest.fixture(scope="module")
def bench():
    sys.path.insert(0, str(BENCH))
    try:
        yield importlib.import_module("benchlib"), importlib.import_module("sweep_throughput")
    finally:
        sys.path.remove(str(BENCH))


@pytest.fixture(scope="module")
def paper(paper_build):
    scene = paper_build.out_dir / "mjcf" / "scene.xml"
    model = load_model(scene, trace=False)
    postures = load_postures(paper_build.out_dir, model)
    cases = [Case(name="crawl", posture=postures["crawl"], slope_rad=math.radians(20.0), friction=0.7,
                  hold_kp_nm_rad=2000.0, settle_s=0.1),
             Case(name="stand", posture=postures["stand"], slope_rad=math.radians(10.0), heading_rad=1.0,
                  friction=0.5, base_mass_delta_kg=3.0, joint_noise_rad=(("LF_KFE", 0.02),), settle_s=0.1)]
    return scene, model, cases


def _roll(setups):
    """mujoco.rollout of setups that all have, or all lack, an xfrc_applied schedule."""
    spec, n = mujoco.mjtState.mjSTATE_CTRL, setups[0].nstep
    control = np.stack([np.broadcast_to(s.ctrl, (n, len(s.ctrl))) for s in setups])
    if setups[0].xfrc is not None:
        spec |= mujoco.mjtState.mjSTATE_XFRC_APPLIED
        control = np.concatenate([control, np.stack([s.xfrc.reshape(n, -1) for s in setups])], axis=2)
    with mujoco.rollout.Rollout(nthread=0) as pool:
        return pool.rollout([s.model for s in setups], [mujoco.MjData(setups[0].model)],
                            np.stack([s.state for s in setups]), control, control_spec=int(spec), nstep=n,
                            initial_warmstart=np.zeros((len(setups), setups[0].model.nv)))


def test_case_setups_and_score_rollouts_give_run_cases_metrics_exactly(paper):
    _, model, holds = paper
    pushed = replace(holds[0], name="pushed", push=Push(force_n=(1500.0, 0.0, 0.0), start_s=0.2, duration_s=0.1))
    cases = [*holds, pushed]
    want = [r.metrics() for r in run_cases(model, cases, sample_hz=50.0, duration_s=0.4, nthread=1)]
    setups = case_setups(model, cases, duration_s=0.4)
    assert [s.nstep for s in setups] == [201] * 3  # one step more than 0.4 s / 2 ms
    assert setups[0].xfrc is None and setups[2].xfrc.shape == (201, model.nbody, 6)
    assert setups[1].model.body_mass.sum() == pytest.approx(model.body_mass.sum() + 3.0, abs=1e-9)
    got = []
    for group, group_cases in ((setups[:2], cases[:2]), (setups[2:], cases[2:])):
        states, sensordata = _roll(group)
        got += [r.metrics() for r in score_rollouts(group, group_cases, states, sensordata, sample_hz=50.0)]
    assert got == want
    assert all(m["status"] == "ok" for m in got)
    # the push (150 N s) moved the robot and bent the GIA: the schedule was applied
    assert got[2]["com_drift_m"] > got[0]["com_drift_m"] + 0.01 and got[2]["giim_min_rad"] < got[0]["giim_min_rad"] - 0.1


def test_physics_copies_step_the_same_states_without_the_engine_sensors(paper, bench):
    scene, model, cases = paper
    benchlib, _ = bench
    plain = benchlib.plain_model(scene)
    assert plain.nsensordata < model.nsensordata and plain.ntex == 0
    raw = case_setups(model, cases, duration_s=0.2, physics=plain)
    sensed = case_setups(model, cases, duration_s=0.2)
    assert raw[0].model.nsensordata == plain.nsensordata
    for a, b in zip(raw, sensed):
        np.testing.assert_array_equal(a.state, b.state)
        np.testing.assert_array_equal(a.ctrl, b.ctrl)
    # the engine's sensors are passive: the recorded trajectories are the same to the bit
    np.testing.assert_array_equal(_roll(raw)[0], _roll(sensed)[0])
    with pytest.raises(Exception, match="physics= must be the same MJCF"):
        case_setups(model, cases, physics=mujoco.MjModel.from_xml_string(
            "<mujoco><worldbody><geom type='plane' size='1 1 .1'/><body><freejoint/>"
            "<geom type='sphere' size='.1'/></body></worldbody></mujoco>"))


def test_run_study_runs_a_plan_subset_and_the_full_study_resumes_from_it(tmp_path, paper_build, bench):
    _, sweep = bench
    spec = parse_study(sweep.study_text(seeds=1, duration_s=0.5, batch=4), tmp_path / "subset.toml")
    plan = expand(spec)
    part = replace(plan, cases=plan.cases[1:4])
    s = run_study(part, tmp_path / "out", progress=False, plots=False, log=lambda m: None)
    assert (s.n_cases, s.n_run, s.n_failed) == (3, 3, 0)
    full = run_study(spec, tmp_path / "out", progress=False, plots=False, log=lambda m: None)
    assert (full.n_cases, full.n_skipped, full.n_run) == (sweep.N_COMBO, 3, sweep.N_COMBO - 3)


def test_arm_lasts_at_least_min_s_and_stops_at_the_pass_that_gets_there(bench):
    benchlib, _ = bench
    a = benchlib.arm(lambda: time.sleep(0.01) or 3, min_s=0.05)
    assert a.wall_s >= 0.05 > a.wall_s - a.passes[-1].wall_s
    assert a.work == 3 * len(a.passes) and a.rate == pytest.approx(a.work / a.wall_s)
    b = benchlib.arm(lambda: (10, 2.5), min_s=10.0, min_passes=2)  # a pass that times itself
    assert len(b.passes) == 4 and b.rate == pytest.approx(4.0)
    assert "min 1 / median 2 / max 5" in benchlib.spread([5, 1, 2], "{:.0f}")


def test_fig7_subset_is_stratified_over_every_slope_and_arm(bench):
    _, sweep = bench
    full = expand(load_study(BENCH.parent / "studies" / "paper_fig7.toml"))
    sub = sweep.stratified(full, 256)
    assert len(sub.cases) == 256 and len({c.case_id for c in sub.cases}) == 256
    strata = {}
    for c in full.cases:
        strata.setdefault((c.slope_deg, c.design_index, c.posture), []).append(c)
    assert len(strata) == 9 * 2
    for key, members in strata.items():
        mine = [c for c in sub.cases if (c.slope_deg, c.design_index, c.posture) == key]
        assert len(mine) in (14, 15) and mine == members[:len(mine)]  # the protocol's first robots
    assert sorted(sum(c.design_index == d for c in sub.cases) for d in (0, 1)) == [128, 128]
    assert sweep.stratified(full, 5000) is full
    with pytest.raises(SystemExit):
        sweep.stratified(full, 17)

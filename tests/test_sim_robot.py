"""Robot scenarios on a built design: postures on flat ground and slopes, sliding, CLI (kneedesign.sim)."""

import json
import math

import numpy as np
import pytest

from kneedesign.build import build_design
from kneedesign.cli import main
from kneedesign.params import load_design
from kneedesign.sim.engine import Case, load_model, run_cases
from kneedesign.sim.postures import POSTURES, load_postures
from kneedesign.sim.randomize import randomize_cases

# The MJCF's servos (kp 500 N m/rad, 80 N m limit) let the crawl pose sag by ~2 cm (HAA splay under the
# knee loads plus ~9 mm soft-contact penetration), which is the crawl pose's whole base clearance. A
# stiffer hold stands in for a policy that keeps the pose; the tests state it explicitly.
HOLD_KP = 2000.0


@pytest.fixture(scope="module")
def build(tmp_path_factory):
    out = tmp_path_factory.mktemp("build") / "paper"
    res = build_design(load_design("paper"), out_dir=out, progress=False, render=False)
    scene = res.out_dir / "mjcf" / "scene.xml"
    return res.out_dir, scene, load_postures(res.out_dir, load_model(scene))


@pytest.fixture(scope="module")
def flat(build):
    _, scene, postures = build
    cases = [Case(name=p, posture=postures[p], friction=0.8, hold_kp_nm_rad=HOLD_KP) for p in POSTURES]
    return run_cases(scene, cases, duration_s=1.5, keep_trace=True)


def test_every_posture_on_flat_ground_is_stable_still_and_clear(flat):
    for r in flat:
        assert r.status == "ok", r.reason
        assert r.giim_min_rad > 0.0, r.case.name
        assert r.com_drift_m < 0.005, r.case.name
        assert not r.base_contact and not r.tumbled, r.case.name


def test_contact_sets_match_the_postures(flat):
    by = {r.case.name: r.trace for r in flat}
    for name in ("stand", "crouch"):  # feet only
        assert by[name].foot[-1].all() and not by[name].knee[-1].any(), name
    assert by["crawl"].foot[-1].all() and by["crawl"].knee[-1].all()  # knees and feet
    # Every loaded contact made it into the support polygon: fewer than the recorded slots carry load.
    from kneedesign.sim.contacts import MAX_SENSED_CONTACTS

    for name, tr in by.items():
        assert (~np.isnan(tr.contacts_m[..., 0])).sum(axis=1).max() < MAX_SENSED_CONTACTS, name
    # Knee contacts are lower and wider than the feet alone: crawl has the largest margin.
    giim = {r.case.name: r.giim_mean_rad for r in flat}
    assert giim["crawl"] > giim["crouch"] > giim["stand"]


def test_crouch_is_lower_than_stand_and_feet_only(build):
    _, _, postures = build
    assert postures["crawl"].base_height_m < postures["crouch"].base_height_m < postures["stand"].base_height_m


def test_low_friction_steep_slope_slides(build):
    _, scene, postures = build
    # mu = 0.3 on 30 deg (> atan 0.3 = 16.7 deg): more than 5 cm within 1 s after settling.
    cases = [Case(name=p, posture=postures[p], slope_rad=math.radians(30.0), friction=0.3, settle_s=0.2,
                  hold_kp_nm_rad=HOLD_KP) for p in ("stand", "crawl")]
    for r in run_cases(scene, cases, duration_s=1.2):
        assert r.status == "ok" and r.com_drift_m > 0.05, (r.case.name, r.com_drift_m)


def test_crawl_cog_is_below_stand_on_every_slope(build):
    _, scene, postures = build
    slopes = [0.0, 10.0, 20.0, 30.0]
    cases = [Case(name=f"{p}{s:g}", posture=postures[p], slope_rad=math.radians(s), friction=0.8,
                  hold_kp_nm_rad=HOLD_KP) for s in slopes for p in ("stand", "crawl")]
    res = run_cases(scene, cases, duration_s=1.0)
    for stand, crawl in zip(res[0::2], res[1::2]):
        assert stand.status == crawl.status == "ok"
        assert crawl.cog_height_m < stand.cog_height_m - 0.2, (crawl.case.name, crawl.cog_height_m, stand.cog_height_m)


def test_robot_case_alone_equals_the_case_in_a_batch(build, flat):
    _, scene, postures = build
    # keep_trace as in `flat`: traced models have the per-limb sensors that the contact metrics need
    (alone,) = run_cases(scene, [flat[1].case], duration_s=1.5, nthread=1, keep_trace=True)
    assert alone.metrics() == flat[1].metrics()


def test_randomisation_is_seeded_and_in_range(build):
    _, _, postures = build
    base = Case(name="r", posture=postures["crawl"], slope_rad=math.radians(20.0))
    a = randomize_cases(base, 16, seed=7, push_force_n=40.0)
    assert a == randomize_cases(base, 16, seed=7, push_force_n=40.0)
    assert a != randomize_cases(base, 16, seed=8, push_force_n=40.0)
    mu = np.array([c.friction for c in a])
    dm = np.array([c.base_mass_delta_kg for c in a])
    assert mu.min() >= 0.3 and mu.max() <= 1.25 and np.abs(dm).max() <= 5.0 and mu.std() > 0.1
    assert all(len(c.joint_noise_rad) == 12 and c.push is not None for c in a)
    assert all(math.hypot(*c.push.force_n[:2]) == pytest.approx(40.0) for c in a)
    # Cases serialise to JSON (for a study's records) and stay hashable (for caching by case).
    assert json.loads(json.dumps(a[0].as_dict()))["posture"]["name"] == "crawl"
    assert len({hash(c) for c in a}) == 16


def test_cli_simulate_prints_metrics_and_writes_figures(build, tmp_path, capsys):
    out_dir, _, _ = build
    out = tmp_path / "run"
    code = main(["simulate", "--build-dir", str(out_dir), "--posture", "crawl", "--slope", "20", "--duration", "1",
                 "--kp", str(HOLD_KP), "--out", str(out), "--render", "--json"])
    assert code == 0
    printed = json.loads(capsys.readouterr().out.split("wrote")[0])
    assert printed["status"] == "ok" and printed["giim_min_rad"] > 0.0
    assert json.loads((out / "metrics.json").read_text())["giim_min_rad"] == printed["giim_min_rad"]
    for png in ("contact_map.png", "snapshot.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_rejects_bad_input_with_exit_2(build, capsys):
    out_dir, _, _ = build
    assert main(["simulate", "--build-dir", str(out_dir), "--slope", "95"]) == 2
    assert "--slope" in capsys.readouterr().err
    assert main(["tilt-table", "--build-dir", str(out_dir), "--rate", "0"]) == 2


def test_cli_tilt_table_reports_mode_and_angle(build, capsys):
    out_dir, _, _ = build
    # Crawl on mu = 0.8: the knees make it tumble-proof well past the friction limit, so it slides
    # near atan(0.8) = 38.7 deg.
    code = main(["tilt-table", "--build-dir", str(out_dir), "--posture", "crawl", "--friction", "0.8",
                 "--rate", "4", "--max-slope", "45", "--kp", str(HOLD_KP)])
    text = capsys.readouterr().out
    assert code == 0 and "slide at" in text
    angle = float(text.split("slide at")[1].split("deg")[0])
    assert angle == pytest.approx(math.degrees(math.atan(0.8)), abs=2.5)

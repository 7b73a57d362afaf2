"""Design optimisation (kneedesign optimize): study-file errors, constraints, invalid designs, kill -9 and
resume, screening then verification, the Pareto front and hypervolume, and one real (cached) design.

Most tests use a cheap analytic evaluator in place of build + FEA + simulation: a "bracket" whose added
mass is 10 w + 5 t [kg] and whose screening safety factor is 200 w + 100 t (w wall, t flange [m]); the
converged check is CONVERGED_RATIO times the screening one, and the range of motion fails from a 12 mm wall.
"""

import itertools
import json
import math
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from kneedesign.cli import main
from kneedesign.errors import InputFileError
from kneedesign.optimize import parse_spec, run_optimization
from kneedesign.optimize.evaluate import SCREENING_BUDGET_S, TrialResult, min_wall_m
from kneedesign.optimize.front import hypervolume, hypervolume_history, nondominated_ranks

HERE = Path(__file__).resolve().parent
CONVERGED_RATIO = 0.8
ROM_WALL_LIMIT_M = 0.012

CHEAP = textwrap.dedent("""\
    [study]
    name = "cheap"
    trials = 8
    seed = 3
    startup_trials = 4
    finalists = 3

    [baseline]
    preset = "paper_first_print"

    [space]
    bracket_wall_thickness_m = {low = 0.003, high = 0.015}
    bracket_flange_thickness_m = {low = 0.004, high = 0.012}

    [objectives]
    added_mass_kg = "min"
    min_safety_factor = "max"

    [constraints]
    min_safety_factor = 2.0
    screening_safety_factor = 2.4
    kfe_full_rom = true
    """)


def cheap_metrics(params: dict, fea_level: str) -> tuple[float, float]:
    w = params.get("bracket_wall_thickness_m", 0.004)
    t = params.get("bracket_flange_thickness_m", 0.006)
    sf = 200 * w + 100 * t
    return 10 * w + 5 * t, sf * (CONVERGED_RATIO if fea_level == "converged" else 1.0)


def cheap(task) -> TrialResult:
    p = dict(task.params)
    mass, sf = cheap_metrics(p, task.fea_level)
    w = p.get("bracket_wall_thickness_m", 0.004)
    return TrialResult("ok", design_hash=f"cheap-{sorted(p.items())}", metrics={"added_mass_kg": mass,
                       "min_safety_factor": sf}, checks={"kfe_full_rom": w < ROM_WALL_LIMIT_M},
                       seconds={"fea_s": 0.0})


def slow_cheap(task) -> TrialResult:
    time.sleep(0.4)
    return cheap(task)


@pytest.fixture()
def cheap_study(tmp_path):
    p = tmp_path / "cheap.toml"
    p.write_text(CHEAP)
    return p


def _trials(out: Path):
    import optuna

    st = optuna.load_study(study_name="cheap", storage=f"sqlite:///{out / 'optuna.sqlite3'}")
    return st.get_trials()


# ------------------------------------------------------------------------------------------ study file
def _bad(tmp_path, text: str) -> str:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(InputFileError) as e:
        parse_spec(text, p)
    return str(e.value)


@pytest.mark.parametrize("change, expect", [
    (("bracket_wall_thickness_m = {low = 0.003, high = 0.015}", "bracket_wall_thickness_m = {low = 0.0001, high = 0.015}"),
     ["[space] bracket_wall_thickness_m", "0.0001", "[0.0008, 0.02] m"]),
    (("bracket_wall_thickness_m = {low = 0.003, high = 0.015}", "bracket_wall_thickness_m = {low = 0.01, high = 0.005}"),
     ["[space] bracket_wall_thickness_m", "high=0.005", "low=0.01"]),
    (("bracket_wall_thickness_m = {low", "bracket_wal_thickness_m = {low"), ["[space] bracket_wal_thickness_m", "unknown key"]),
    (('added_mass_kg = "min"', 'added_mass_kg = "least"'), ['[objectives] added_mass_kg', "'least'", '"min" or "max"']),
    (('added_mass_kg = "min"', 'beauty = "max"'), ["[objectives] beauty", "unknown objective", "giim_mean_rad"]),
    (("min_safety_factor = 2.0\n", "min_safety_factor = -1\n"), ["[constraints] min_safety_factor", "-1", "(0, 100]"]),
    (("screening_safety_factor = 2.4", "screening_safety_factor = 1.5"), ["[constraints] screening_safety_factor",
                                                                          "1.5", "[2, 100]"]),
    (("kfe_full_rom = true", "kfe_full_rom = 1"), ["[constraints] kfe_full_rom", "true (must pass)"]),
    (("kfe_full_rom = true", "rom = true"), ["[constraints] rom", "unknown constraint"]),
    (("trials = 8", "trials = 0"), ["[study] trials", "0 is out of range", "[1, 100000]"]),
    (("seed = 3", 'sampler = "cmaes"'), ["[study] sampler", "'cmaes'", "tpe, nsga2"]),
    (("[constraints]", "[cases]\nslope_deg = [95]\n[constraints]"), ["[cases] slope_deg", "95", "[0, 89]"]),
    (("[constraints]", "[cases]\nposture = [\"sit\"]\n[constraints]"), ["[cases] posture", "'sit'", "stand, crawl"]),
    (('preset = "paper_first_print"', 'preset = "paper_first_print"\nbracket_bolt_count = 2'),
     ["[baseline] bracket_bolt_count", "[3, 16]"]),
    (('added_mass_kg = "min"', 'giim_mean = "max"'), ["[objectives] giim_mean", "needs a [cases] table"]),
])
def test_bad_study_files_name_the_key_the_value_and_the_valid_range(tmp_path, change, expect):
    msg = _bad(tmp_path, CHEAP.replace(*change))
    assert "\n" not in msg and "bad.toml:" in msg
    for part in expect:
        assert part in msg, (part, msg)


def test_bad_study_through_the_cli_exits_2_in_one_line_and_writes_nothing(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text(CHEAP.replace("high = 0.015", "high = 0.5"))
    out = tmp_path / "out"
    assert main(["optimize", str(p), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bracket_wall_thickness_m" in err and "[0.0008, 0.02] m" in err
    assert "Traceback" not in err and not out.exists()
    assert main(["optimize", str(tmp_path / "none.toml"), "--out", str(out)]) == 2
    p.write_text(CHEAP)
    assert main(["optimize", str(p), "--out", str(out), "--trials", "0"]) == 2
    assert main(["optimize", str(p), "--out", str(out), "--workers", "0"]) == 2
    assert not out.exists()


def test_bad_out_path_or_scheduler_exits_2_and_writes_nothing(cheap_study, tmp_path, capsys):
    (tmp_path / "afile").write_text("mine")
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["optimize", str(cheap_study), "--out", str(tmp_path / "afile"), "--quiet"]) == 2
    assert main(["optimize", str(cheap_study), "--out", str(tmp_path / "afile" / "o"), "--quiet"]) == 2
    assert main(["optimize", str(cheap_study), "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:1",
                 "--quiet"]) == 2
    errs = capsys.readouterr().err.splitlines()
    assert len(errs) == 3 and "not a folder" in errs[0] and "is a file" in errs[1] and "cannot connect" in errs[2]
    assert sorted(p.name for p in tmp_path.iterdir()) == before and (tmp_path / "afile").read_text() == "mine"


def test_issue_names_of_giim_are_aliases_and_cases_parse_like_a_sweep(tmp_path):
    text = CHEAP.replace('added_mass_kg = "min"', 'giim_mean_per_s = "max"').replace(
        "[constraints]", "[cases]\nposture = [\"crawl\"]\nslope_deg = [0, 20, 30]\n[constraints]")
    spec = parse_spec(text, tmp_path / "s.toml")
    assert spec.objectives[0] == ("giim_mean_rad", "max")
    assert spec.cases.axis("slope_deg").values == (0.0, 20.0, 30.0) and spec.cases.postures == ("crawl",)


def test_shipped_bracket_study_parses_as_the_issue_asks():
    spec = __import__("kneedesign.optimize", fromlist=["load_spec"]).load_spec(HERE.parent / "studies" / "bracket_opt.toml")
    assert spec.trials == 200 and spec.objectives == (("added_mass_kg", "min"), ("min_safety_factor", "max"))
    assert {d.name for d in spec.space} == {"bracket_wall_thickness_m", "bracket_flange_thickness_m",
                                            "bracket_fillet_radius_m", "bracket_face_fillet_radius_m",
                                            "bracket_bolt_count", "bracket_clamp_length_m", "bracket_flange_radius_m",
                                            "bracket_axle_flats_ratio", "bracket_axle_fillet_radius_m"}
    assert spec.checks == ("kfe_full_rom",) and spec.required_sf == 2.0
    # calibrated from the last run's finalists; before one exists, the default margin 1.2 x the required SF
    assert spec.screening_calibrated and spec.screening_sf == pytest.approx(2.4)
    assert spec.loads.name == "crawl_uphill20.csv" and spec.loads.is_file()  # the crawl's own loads, checked too
    assert spec.cases.postures == ("crawl",) and spec.cases.axis("slope_deg").values == (0.0, 20.0, 30.0)
    d = spec.baseline_design()
    assert d.shin_tilt_deg == 7.0 and d.bracket_material == "pa12_sls"


def test_a_space_with_a_quietly_defaulted_parameter_enqueues_the_baseline(tmp_path):
    """`bracket_face_fillet_radius_m` is left out of Design.as_dict() at its default (so old designs keep their
    hashes); the shipped bracket_opt.toml searches it, and taking the baseline trial from as_dict() raised
    KeyError before any trial ran."""
    text = CHEAP.replace("[objectives]", "bracket_face_fillet_radius_m = {low = 0.0, high = 0.004}\n\n[objectives]")
    (tmp_path / "q.toml").write_text(text)
    s = run_optimization(tmp_path / "q.toml", tmp_path / "out", trials=2, evaluator=cheap, progress=False,
                         log=lambda m: None)
    trials = _trials(tmp_path / "out")
    assert s.n_complete == 2 and trials[0].user_attrs.get("baseline")
    assert trials[0].params["bracket_face_fillet_radius_m"] == 0.0



AXLE_SPACE = """\
    bracket_fillet_radius_m = {low = 0.0, high = 0.008}
    bracket_face_fillet_radius_m = {low = 0.0, high = 0.004}
    bracket_flange_radius_m = {low = 0.045, high = 0.065}
    bracket_bolt_count = {low = 6, high = 12}
    bracket_clamp_length_m = {low = 0.03, high = 0.07}
    bracket_axle_flats_ratio = {low = 0.5, high = 0.68}
    bracket_axle_fillet_radius_m = {low = 0.0, high = 0.005}
    """


def test_an_enqueued_preset_is_evaluated_as_that_preset_s_design(tmp_path):
    """`[study] enqueue = ["paper"]` puts the shipped design among the trials (after the baseline), as the preset
    itself: its trial's design has the preset's hash; a preset the space cannot reproduce is refused."""
    from kneedesign.params import load_design

    space = CHEAP.replace("bracket_wall_thickness_m = {low = 0.003", "bracket_wall_thickness_m = {low = 0.010")
    space = space.replace("high = 0.012}\n\n[objectives]", "high = 0.016}\n" + textwrap.dedent(AXLE_SPACE) + "\n[objectives]")
    text = space.replace('finalists = 3', 'finalists = 3\nenqueue = ["paper"]')
    spec = parse_spec(text, tmp_path / "e.toml")
    ((name, params),) = spec.enqueue
    assert name == "paper" and spec.design(dict(params)).hash == load_design("paper").hash
    (tmp_path / "e.toml").write_text(text)
    s = run_optimization(tmp_path / "e.toml", tmp_path / "out", trials=3, evaluator=cheap, progress=False,
                         log=lambda m: None)
    trials = _trials(tmp_path / "out")
    first = [t for t in trials if not t.user_attrs.get("baseline")][0]  # the baseline, when in the space, is first
    assert s.n_complete == 3 and first.user_attrs.get("enqueued") == "paper" and first.params == dict(params)
    assert sum(bool(t.user_attrs.get("enqueued")) for t in trials) == 1
    # without the axle fillet in the space the trial would be the paper preset on the first print's sharp axle
    with pytest.raises(InputFileError, match=r"\[study\] enqueue: preset 'paper' differs from the baseline outside "
                                             r"the \[space\] \(in bracket_axle_fillet_radius_m\)"):
        parse_spec(text.replace("bracket_axle_fillet_radius_m = {low = 0.0, high = 0.005}", ""), tmp_path / "e.toml")
    with pytest.raises(InputFileError, match=r"enqueue: preset 'paper' is outside the \[space\] in bracket_wall"):
        parse_spec(text.replace("{low = 0.010, high = 0.015}", "{low = 0.0147, high = 0.015}"), tmp_path / "e.toml")
    with pytest.raises(InputFileError, match=r"enqueue: 'nope' is not valid: one of"):
        parse_spec(text.replace('["paper"]', '["nope"]'), tmp_path / "e.toml")

def understating(task) -> TrialResult:
    """A screening that understates: SF 85 w + 80 t, converged 1.1 x that; mass 10 w + 5 t; ROM always."""
    p = dict(task.params)
    w, t = p.get("bracket_wall_thickness_m", 0.004), p.get("bracket_flange_thickness_m", 0.006)
    sf = (85 * w + 80 * t) * (1.1 if task.fea_level == "converged" else 1.0)
    return TrialResult("ok", design_hash=f"u-{sorted(p.items())}", metrics={"added_mass_kg": 10 * w + 5 * t,
                       "min_safety_factor": sf}, checks={"kfe_full_rom": True}, seconds={"fea_s": 0.0})


def test_designs_screening_cannot_decide_are_verified_and_can_be_recommended(tmp_path):
    """The shipped design (14.6 mm wall, 14.3 mm flange) screens at 2.385, below the 2.4 margin, so it is not on
    the feasible front; verified converged (2.62 >= 2.0) it is a finalist. Trials lighter than every candidate that
    screen between the required 2.0 and the margin are verified too (the 2 lightest, as `finalists` = 2): converged
    1.1 x their screening SF, they pass, and the lightest is recommended (as trial 177 of the 200-trial study was,
    29.5 g below the shipped design it had recommended)."""
    space = CHEAP.replace("bracket_wall_thickness_m = {low = 0.003", "bracket_wall_thickness_m = {low = 0.010")
    space = space.replace("high = 0.012}\n\n[objectives]", "high = 0.016}\n" + textwrap.dedent(AXLE_SPACE) + "\n[objectives]")
    text = space.replace('finalists = 3', 'finalists = 2\nenqueue = ["paper"]')
    (tmp_path / "e.toml").write_text(text)
    run_optimization(tmp_path / "e.toml", tmp_path / "out", trials=12, evaluator=understating, progress=False,
                     log=lambda m: None)
    summary = json.loads((tmp_path / "out" / "finalists.json").read_text())
    trials = _trials(tmp_path / "out")
    paper = [t for t in trials if t.user_attrs.get("enqueued") == "paper"][0]
    assert paper.user_attrs["metrics"]["min_safety_factor"] == pytest.approx(2.385)
    entries = {e["trial"]: e for e in summary["finalists"] + summary["dropped"]}
    e = entries[paper.number]
    assert e["enqueued"] == "paper" and e["pareto_rank"] is None and not e["below_screening_margin"]
    assert e["converged"]["min_safety_factor"] == pytest.approx(2.6235) and "rank" in e
    sf = lambda t: t.user_attrs["metrics"]["min_safety_factor"]  # noqa: E731
    mass = lambda t: t.user_attrs["metrics"]["added_mass_kg"]  # noqa: E731
    near = sorted((t for t in trials if t.state.name == "COMPLETE" and not t.user_attrs.get("baseline")
                   and 2.0 <= sf(t) < 2.4 and mass(t) < mass(paper)), key=mass)[:2]
    assert near  # (the seeded run has them)
    assert {n for n, x in entries.items() if x["below_screening_margin"]} == {t.number for t in near}
    assert len(entries) == 3 + len(near)  # the 2 best of the front, the preset and those below the margin
    assert [x["trial"] for x in summary["finalists"]][:len(near)] == [t.number for t in near]  # pass, lightest first
    assert summary["recommended"] == {"trial": near[0].number, "design_hash": near[0].user_attrs["design_hash"],
                                      "enqueued": None, "objective": "added_mass_kg",
                                      "value": pytest.approx(mass(near[0]))}
    rows = list(__import__("csv").DictReader((tmp_path / "out" / "finalists.csv").open()))
    assert [r["enqueued"] for r in rows if r["rank"] == str(e["rank"])] == ["paper"]
    assert main(["report", str(tmp_path / "out"), "--html"]) == 0
    html = (tmp_path / "out" / "report.html").read_text()
    assert f"Recommended: trial {near[0].number}" in html


# ------------------------------------------------------------------------------------------ constraints
N_RUN = 12


@pytest.fixture(scope="module")
def cheap_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("cheap")
    (d / "cheap.toml").write_text(CHEAP)
    out = d / "out"
    s = run_optimization(d / "cheap.toml", out, trials=N_RUN, evaluator=cheap, progress=False, log=lambda m: None)
    return s, out


def test_constraints_mark_infeasible_trials(cheap_run):
    s, out = cheap_run
    trials = _trials(out)
    assert s.n_complete == N_RUN and len(trials) == N_RUN
    n_feasible = 0
    for t in trials:
        mass, sf = cheap_metrics(t.params, "screening")
        c = t.constraints
        assert c["min_safety_factor"] == pytest.approx((2.4 - sf) / 2.4)
        assert c["kfe_full_rom"] == (0.0 if t.params["bracket_wall_thickness_m"] < ROM_WALL_LIMIT_M else 1.0)
        assert c["design_valid"] == 0.0
        ok = sf >= 2.4 and t.params["bracket_wall_thickness_m"] < ROM_WALL_LIMIT_M
        assert (all(v <= 0 for v in c.values())) == ok
        n_feasible += ok
        if not ok:
            assert t.user_attrs["reason"].startswith("violates ")
    assert s.n_feasible == n_feasible
    # the baseline (4 mm wall, 6 mm flange: SF 1.4) enters as trial 0 and is infeasible
    assert trials[0].user_attrs.get("baseline") and trials[0].params == {"bracket_wall_thickness_m": 0.004,
                                                                         "bracket_flange_thickness_m": 0.006}
    import csv

    rows = list(csv.DictReader((out / "trials.csv").open()))
    assert [int(r["number"]) for r in rows] == list(range(N_RUN))
    assert sum(r["feasible"] == "True" for r in rows) == n_feasible
    front = list(csv.DictReader((out / "pareto.csv").open()))
    assert front and all(r["feasible"] == "True" and r["pareto_rank"] == "0" for r in front)
    import optuna  # Optuna's own constrained front is the same set of trials

    st = optuna.load_study(study_name="cheap", storage=f"sqlite:///{out / 'optuna.sqlite3'}")
    assert {t.number for t in st.best_trials} == {int(r["number"]) for r in front}
    for name in ("plots/front.png", "plots/hypervolume.png", "finalists.csv", "finalists.json", "study.toml"):
        assert (out / name).stat().st_size > 0, name


def test_screening_then_verification_drops_what_fails_converged(cheap_run):
    """Converged SF = 0.8 x screening, so the 2.4 margin is not enough: a finalist whose screening SF is below
    2.5 fails converged and is dropped; the +25 % error and the screening SF that was needed are reported."""
    import json

    _, out = cheap_run
    summary = json.loads((out / "finalists.json").read_text())
    verified = summary["finalists"] + summary["dropped"]
    assert len([e for e in verified if not e["below_screening_margin"]]) == 3
    # the lighter trials that screened between 2.0 and the margin are verified too, and fail (0.8 x < 2.4)
    assert all(e in summary["dropped"] for e in verified if e["below_screening_margin"])
    for e in verified:
        assert e["sf_error"] == pytest.approx(1 / CONVERGED_RATIO - 1)
        assert e["converged"]["min_safety_factor"] == pytest.approx(CONVERGED_RATIO * e["screening"]["min_safety_factor"])
        assert (e in summary["dropped"]) == (e["converged"]["min_safety_factor"] < 2.0)
    assert summary["screening_error"]["needed_screening_safety_factor"] == pytest.approx(2.0 / CONVERGED_RATIO)
    masses = [e["converged"]["added_mass_kg"] for e in summary["finalists"]]
    assert masses == sorted(masses) and [e["rank"] for e in summary["finalists"]] == list(range(1, len(masses) + 1))
    base_mass, base_sf = cheap_metrics({}, "converged")
    for e in summary["finalists"]:
        m = e["converged"]
        assert e["gain_pct"]["added_mass_kg"] == pytest.approx(100 * (base_mass - m["added_mass_kg"]) / base_mass)
        assert e["gain_pct"]["min_safety_factor"] == pytest.approx(100 * (m["min_safety_factor"] - base_sf) / base_sf)


def test_calibrated_screening_margin_is_written_and_the_next_run_uses_it(tmp_path):
    """`screening_safety_factor = "calibrated"`: the first run uses the default 1.2 x 2.0 = 2.4; its finalists
    (converged = 0.8 x screening: every ratio 1.25, spread 0) calibrate the margin 1.25 into finalists.json;
    the resumed run screens at 2.5, re-judges the earlier trials by it, and then no finalist fails converged (but
    the lighter trials below the margin, verified too, do)."""
    import csv
    import json

    from kneedesign.optimize.report import screening_calibration

    study = tmp_path / "cal.toml"
    study.write_text(CHEAP.replace("screening_safety_factor = 2.4", 'screening_safety_factor = "calibrated"'))
    out = tmp_path / "out"
    msgs: list[str] = []
    run_optimization(study, out, trials=10, evaluator=cheap, progress=False, log=msgs.append)
    first = json.loads((out / "finalists.json").read_text())
    assert first["screening_safety_factor"] == pytest.approx(2.4) and any("default margin" in m for m in msgs)
    cal = first["screening_calibration"]
    n_cal = 3 + sum(e["below_screening_margin"] for e in first["finalists"] + first["dropped"])  # (those verified too)
    assert cal["n"] == n_cal and cal["ratio_spread"] == pytest.approx(0.0, abs=1e-12)
    assert cal["margin"] == pytest.approx(1 / CONVERGED_RATIO) and cal["screening_safety_factor"] == pytest.approx(2.5)
    msgs.clear()
    run_optimization(study, out, trials=16, evaluator=cheap, progress=False, log=msgs.append)
    assert any(m.startswith(f"screening safety factor 2.5: calibrated on {n_cal} verified finalist(s)") for m in msgs)
    second = json.loads((out / "finalists.json").read_text())
    assert second["screening_safety_factor"] == pytest.approx(2.5)
    assert all(e["below_screening_margin"] for e in second["dropped"])  # (those below the margin fail: 0.8 x)
    assert all(e["converged"]["min_safety_factor"] >= 2.0 - 1e-9 for e in second["finalists"])
    rows = list(csv.DictReader((out / "trials.csv").open()))
    assert len(rows) == 16
    for r in rows:  # every trial, of either run, judged at 2.5
        p = {k: float(r[k]) for k in ("bracket_wall_thickness_m", "bracket_flange_thickness_m")}
        _, sf = cheap_metrics(p, "screening")
        ok = sf >= 2.5 and p["bracket_wall_thickness_m"] < ROM_WALL_LIMIT_M
        assert (r["feasible"] == "True") == ok
    # the spread widens the margin: ratios 1.1 and 1.3 -> 1.3 + their sample standard deviation (0.1414)
    assert screening_calibration([1.1, 1.3], 2.0)["margin"] == pytest.approx(1.3 + 0.2 / math.sqrt(2))
    assert screening_calibration([], 2.0)["margin"] is None


def test_the_margin_is_calibrated_on_the_checks_that_converged(tmp_path):
    """A converged check that stopped unconverged (fea_converged 0: the element cap, or a crease whose peak grows
    at every level) has no converged SF to measure the screening against: it is listed, not calibrated on. Here
    the odd trials' checks stop unconverged at half the screening SF (ratio 2), the others converge at 0.8 x."""
    import json

    def evaluator(task):
        r = cheap(task)
        if task.fea_level != "converged" or task.number < 0:
            return r
        odd = task.number % 2 == 1
        _, sf = cheap_metrics(dict(task.params), "screening")
        return TrialResult("ok", design_hash=r.design_hash, checks=r.checks, seconds=r.seconds,
                           metrics={**r.metrics, "min_safety_factor": sf * (0.5 if odd else CONVERGED_RATIO),
                                    "fea_converged": 0.0 if odd else 1.0})

    study = tmp_path / "cal.toml"
    study.write_text(CHEAP.replace("screening_safety_factor = 2.4", 'screening_safety_factor = "calibrated"'))
    run_optimization(study, tmp_path / "out", trials=10, evaluator=evaluator, progress=False, log=lambda m: None)
    summary = json.loads((tmp_path / "out" / "finalists.json").read_text())
    checked = [e for e in summary["finalists"] + summary["dropped"] if e.get("sf_error") is not None]
    odd = sorted(e["trial"] for e in checked if e["trial"] % 2 == 1)
    assert odd and len(odd) < len(checked)  # both kinds were verified
    cal = summary["screening_calibration"]
    assert sorted(cal["left_out_unconverged"]) == odd and cal["n"] == len(checked) - len(odd)
    assert cal["ratio_max"] == pytest.approx(1 / CONVERGED_RATIO) and cal["ratio_spread"] == pytest.approx(0.0, abs=1e-12)
    assert summary["screening_error"]["max"] == pytest.approx(1.0)  # the report still shows every check's error


def test_invalid_design_is_an_infeasible_trial_with_its_reason(tmp_path):
    """Every point of this space puts the bolt circle through the 45 mm flange's edge: params.py refuses it,
    and the real evaluator records it as infeasible without building anything."""
    text = CHEAP.replace("bracket_flange_thickness_m = {low = 0.004, high = 0.012}",
                         "bracket_bolt_circle_radius_m = {low = 0.05, high = 0.07}")
    p = tmp_path / "s.toml"
    p.write_text(text.replace("trials = 8", "trials = 3").replace("finalists = 3", "finalists = 0"))
    out = tmp_path / "out"
    s = run_optimization(p, out, progress=False, log=lambda m: None)
    trials = _trials(out)
    assert s.n_complete == 3 and s.n_feasible == 0 and len(trials) == 3
    for t in trials:
        assert t.state.name == "COMPLETE" and t.user_attrs["status"] == "invalid"
        assert "bracket_bolt_circle_radius_m" in t.user_attrs["reason"] and "cuts the flange edge" in t.user_attrs["reason"]
        assert t.constraints["design_valid"] == 1.0
        assert t.values == [math.inf, -math.inf]  # worst in both directions
    assert not (out / "designs").exists() or not list((out / "designs").iterdir())  # nothing was built


# ------------------------------------------------------------------------------------------ kill -9
CHILD = ("import sys; sys.path.insert(0, sys.argv[3]); import test_optimize as t; "
         "from kneedesign.optimize import run_optimization; "
         "run_optimization(sys.argv[1], sys.argv[2], evaluator=t.slow_cheap, progress=False)")


def _n_complete(db: Path) -> int:
    """COMPLETE trials in the store, read as another process would (0 while it does not exist yet)."""
    if not db.is_file():
        return 0
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=0.1)
        try:
            return con.execute("SELECT COUNT(*) FROM trials WHERE state = 'COMPLETE'").fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error:
        return 0


def test_kill9_mid_run_then_resume_ends_with_exactly_8_complete_trials(cheap_study, tmp_path):
    out = tmp_path / "out"
    db = out / "optuna.sqlite3"
    with subprocess.Popen([sys.executable, "-c", CHILD, str(cheap_study), str(out), str(HERE)],
                          env=dict(os.environ), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE) as proc:
        try:
            deadline = time.monotonic() + 120
            while proc.poll() is None and time.monotonic() < deadline and _n_complete(db) < 2:
                time.sleep(0.02)
            assert proc.poll() is None, proc.stderr.read().decode()
        finally:
            proc.send_signal(signal.SIGKILL)  # the with block then waits for it
    before = {t.number: t for t in _trials(out)}
    n_before = sum(t.state.name == "COMPLETE" for t in before.values())
    assert 2 <= n_before < 8  # killed mid-run
    running = [n for n, t in before.items() if t.state.name == "RUNNING"]
    from kneedesign.fsutil import HOST_TAG

    stale = out / "designs" / f".build-0123456789abcdef.tmp-{proc.pid}-{HOST_TAG}-x1y2z3"  # a killed trial's build
    (stale / "build").mkdir(parents=True)
    (out / "designs" / "mine.txt").write_text("not the tool's")
    msgs = []
    s = run_optimization(cheap_study, out, evaluator=cheap, progress=False, log=msgs.append)
    after = {t.number: t for t in _trials(out)}
    complete = [t for t in after.values() if t.state.name == "COMPLETE"]
    assert s.n_complete == len(complete) == 8
    assert not [t for t in after.values() if t.state.name == "RUNNING"]
    assert sorted(after) == list(range(len(after)))  # numbers dense, each once
    failed = [t for t in after.values() if t.state.name == "FAIL"]
    assert all("interrupted" in t.user_attrs.get("reason", "") for t in failed)  # only a kill inside ask()
    assert len(after) == 8 + len(failed)
    for n, t in before.items():
        if t.state.name == "COMPLETE":  # untouched
            assert after[n].values == t.values and after[n].params == t.params
            assert after[n].datetime_complete == t.datetime_complete
    for n in running:  # the killed trial is finished under its own number, with its own parameters
        if before[n].params.keys() == {"bracket_wall_thickness_m", "bracket_flange_thickness_m"}:
            assert after[n].state.name == "COMPLETE" and after[n].params == before[n].params
            assert after[n].values == list(cheap_metrics(before[n].params, "screening"))
    assert s.n_resumed_running == len(running)
    assert not stale.exists() and (out / "designs" / "mine.txt").read_text() == "not the tool's"
    params = [tuple(sorted(t.params.items())) for t in complete]
    assert len(set(params)) == 8  # no point evaluated twice (the resumed sampler does not replay its seed)


def test_worker_processes_reach_the_same_count(cheap_study, tmp_path):
    out = tmp_path / "out"
    s = run_optimization(cheap_study, out, trials=6, workers=2, evaluator=cheap, progress=False, log=lambda m: None)
    trials = _trials(out)
    assert s.n_complete == 6 and sum(t.state.name == "COMPLETE" for t in trials) == 6
    assert len({t.user_attrs["result"]["worker"] for t in trials}) <= 2




def dying_search(task) -> TrialResult:
    """`cheap`, except that the first evaluation of trial $KD_TEST_DIE_AT kills its worker process (the OOM
    killer: no exception, no result); the marker file $KD_TEST_DIED says it happened."""
    marker = Path(os.environ["KD_TEST_DIED"])
    if task.fea_level == "screening" and str(task.number) == os.environ["KD_TEST_DIE_AT"] and not marker.exists():
        marker.write_text("died")
        os._exit(9)
    return cheap(task)


def test_a_search_worker_killed_mid_trial_costs_no_trial(cheap_study, tmp_path, monkeypatch):
    """A screening worker killed by the OOM killer (trial 142 of a 200-trial search): its trial and the dead pool's
    other trials run again in a new pool, and the search reaches its count with every trial complete."""
    monkeypatch.setenv("KD_TEST_DIE_AT", "3")
    monkeypatch.setenv("KD_TEST_DIED", str(tmp_path / "died"))
    out = tmp_path / "out"
    s = run_optimization(cheap_study, out, trials=8, workers=2, evaluator=dying_search, progress=False,
                         log=lambda m: None)
    trials = _trials(out)
    assert (tmp_path / "died").exists()
    assert s.n_complete == 8 and [t.state.name for t in trials] == ["COMPLETE"] * 8
    assert len({tuple(sorted(t.params.items())) for t in trials}) == 8


def _die():
    os._exit(9)


def test_submit_to_a_pool_whose_worker_died_gives_a_broken_future_not_an_exception():
    """A worker that died between the caller's wait and its next submit made ProcessPoolExecutor.submit raise
    BrokenProcessPool in the search loop: a traceback, and the 200-trial run stopped at trial 142. The executor now
    hands back a future that holds it, which the loop's dead-worker path re-queues (and renews the pool for)."""
    from concurrent.futures import BrokenExecutor

    from kneedesign.studies.runner import Executor

    ex = Executor(workers=2, threads=1, scheduler=None, lanes=None)
    try:
        with pytest.raises(BrokenExecutor):
            ex.submit(_die).result(timeout=60)
        fut = ex.submit(abs, -1)  # the pool is broken now: raised here before
        assert isinstance(fut.exception(timeout=5), BrokenExecutor)
        ex.renew()
        assert ex.submit(abs, -2).result(timeout=60) == 2
    finally:
        ex.close()

def dying_verification(task) -> TrialResult:
    """`cheap`, except that the first finalist's converged check kills its worker process (as the OOM killer
    does: no exception, no result) - the baseline's number is -1, finalists have their trial numbers."""
    if task.fea_level == "converged" and task.number >= 0 and os.environ.get("KD_TEST_DIE_AT") == str(task.number):
        flag = os.environ.get("KD_TEST_DIED")
        if flag is None:
            os._exit(9)
        if not os.path.exists(flag):  # the first time only
            open(flag, "w").close()
            os._exit(9)
    return cheap(task)


def test_a_finalist_whose_worker_dies_is_reported_and_the_others_still_verified(cheap_study, tmp_path, monkeypatch):
    """A worker killed during a converged check (the OOM killer, on a check refined for a log) broke the pool,
    and the next finalist's submit raised BrokenProcessPool: a traceback, no finalists.json. Now that finalist is
    dropped with the reason and the pool renewed for the rest."""
    out = tmp_path / "out"
    run_optimization(cheap_study, out, trials=8, workers=2, evaluator=cheap, progress=False, log=lambda m: None)
    first = json.loads((out / "finalists.json").read_text())
    victim = first["finalists"][0]["trial"]
    monkeypatch.setenv("KD_TEST_DIE_AT", str(victim))
    (out / "finalists.json").unlink()
    run_optimization(cheap_study, out, trials=8, workers=2, evaluator=dying_verification, progress=False,
                     log=lambda m: None)
    summary = json.loads((out / "finalists.json").read_text())
    (dead,) = [e for e in summary["dropped"] if e["trial"] == victim]
    assert "worker process died during the converged check" in dead["reason"]
    others = {e["trial"] for e in first["finalists"]} - {victim}
    assert others and others == {e["trial"] for e in summary["finalists"]}  # verified after the death

def pid_recording(task) -> TrialResult:
    """`cheap`, noting "<fea level> <pid> <MKL threads> <start> <end>" of every evaluation in the file
    $KD_TEST_PIDS (a converged check takes 1 s, so that two at once overlap)."""
    t0 = time.time()
    res = cheap(task)
    if task.fea_level == "converged":
        time.sleep(1.0)
    with open(os.environ["KD_TEST_PIDS"], "a") as f:
        f.write(f"{task.fea_level} {os.getpid()} {os.environ.get('MKL_NUM_THREADS')} {t0} {time.time()}\n")
    return res


@pytest.mark.parametrize("room", [2, 1])
def test_verification_runs_in_new_worker_processes(cheap_study, tmp_path, monkeypatch, room):
    """The search's workers keep the heap of their largest trial (7.8 and 8.8 GB resident after the 200-trial run),
    and a converged check beside such an idle worker died for memory: each check gets a new process of its own, as
    many at once as the available memory holds at VERIFY_CHECK_BYTES each (up to --workers), their MKL sharing the
    cores (one alone gets every core: with a search worker's share, one core stood idle)."""
    from kneedesign.optimize import report
    from kneedesign.studies.runner import _available_memory_bytes, cpu_count

    # room for `room` checks (and not one more) in what the machine has free now
    monkeypatch.setattr(report, "VERIFY_CHECK_BYTES", _available_memory_bytes() / (room + 0.5))
    monkeypatch.setenv("KD_TEST_PIDS", str(tmp_path / "pids"))
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    logged = []
    run_optimization(cheap_study, tmp_path / "out", trials=6, workers=2, evaluator=pid_recording, progress=False,
                     log=logged.append)
    seen = [line.split() for line in (tmp_path / "pids").read_text().splitlines()]
    search = {pid for level, pid, *_ in seen if level == "screening"}
    verify = {pid for level, pid, *_ in seen if level == "converged"}
    checks = [pid for level, pid, *_ in seen if level == "converged"]
    assert search and verify and not search & verify and len(checks) >= 3 and len(verify) == len(checks)
    assert {mkl for level, _, mkl, *_ in seen if level == "screening"} == {str(max(1, cpu_count() // 2))}
    assert {mkl for level, _, mkl, *_ in seen if level == "converged"} == {str(max(1, cpu_count() // room))}
    spans = sorted((float(t0), float(t1)) for level, _, _, t0, t1 in seen if level == "converged")
    overlapping = any(b0 < a1 for (_, a1), (b0, _) in zip(spans, spans[1:]))
    assert overlapping == (room == 2)  # two at once, or strictly one after the other
    assert any("2 at a time" in m for m in logged) == (room == 2)


def test_heavy_tasks_at_once_by_the_memory_and_unknown_memory_bounds_nothing(monkeypatch):
    """`Executor.heavy` runs min(workers, tasks, available memory // a task's) at once, at least one; where the
    memory cannot be read (`_available_memory_bytes` gives infinity) it raised ValueError (int(inf // x), a nan)."""
    from kneedesign.studies import runner

    ex = runner.Executor(workers=2, threads=1, scheduler=None, lanes=None)
    try:
        for avail, most, k in [(math.inf, 5, 2), (math.inf, 1, 1), (25e9, 5, 2), (15e9, 5, 1), (1e9, 5, 1)]:
            monkeypatch.setattr(runner, "_available_memory_bytes", lambda a=avail: a)
            assert ex.heavy(most, 10e9) == k
    finally:
        ex.close()


def test_a_check_killed_beside_another_runs_again_alone(cheap_study, tmp_path, monkeypatch):
    """Two checks at once can outgrow the memory MemAvailable promised (another job's): a check whose worker is
    killed while two run runs again, and the checks left run one at a time; it is then verified."""
    from kneedesign.optimize import report
    from kneedesign.studies.runner import _available_memory_bytes

    out = tmp_path / "out"
    run_optimization(cheap_study, out, trials=8, workers=2, evaluator=cheap, progress=False, log=lambda m: None)
    first = json.loads((out / "finalists.json").read_text())
    victim = first["finalists"][0]["trial"]
    monkeypatch.setattr(report, "VERIFY_CHECK_BYTES", _available_memory_bytes() / 2.5)
    monkeypatch.setenv("KD_TEST_DIE_AT", str(victim))
    monkeypatch.setenv("KD_TEST_DIED", str(tmp_path / "died"))  # dies the first time only
    (out / "finalists.json").unlink()
    logged = []
    run_optimization(cheap_study, out, trials=8, workers=2, evaluator=dying_verification, progress=False,
                     log=logged.append)
    summary = json.loads((out / "finalists.json").read_text())
    assert (tmp_path / "died").exists()
    assert any(f"trial {victim}'s converged check died" in m and "runs again" in m for m in logged)
    for group in ("finalists", "dropped"):  # as without the death
        assert [(e["trial"], e.get("reason")) for e in summary[group]] == [(e["trial"], e.get("reason"))
                                                                          for e in first[group]]


def test_dask_scheduler_path(cheap_study, tmp_path):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None,
                                  protocol="tcp://") as cluster:
        s = run_optimization(cheap_study, tmp_path / "out", trials=4, scheduler=cluster.scheduler_address,
                             evaluator=cheap, progress=False, log=lambda m: None)
    assert s.n_complete == 4 and len(_trials(tmp_path / "out")) == 4


def test_changed_definition_exits_2_unless_no_resume(cheap_study, tmp_path, capsys):
    out = tmp_path / "out"
    run_optimization(cheap_study, out, trials=2, evaluator=cheap, progress=False, log=lambda m: None)
    cheap_study.write_text(CHEAP.replace("seed = 3", "seed = 4"))
    assert main(["optimize", str(cheap_study), "--out", str(out), "--quiet", "--trials", "2"]) == 2
    err = capsys.readouterr().err
    assert "definition differs" in err and "--no-resume" in err and err.count("\n") == 1
    s = run_optimization(cheap_study, out, trials=2, resume=False, evaluator=cheap, progress=False,
                         log=lambda m: None)
    assert s.n_complete == 2 and len(_trials(out)) == 2


def test_damaged_store_exits_2_and_no_resume_moves_it_aside(cheap_study, tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "optuna.sqlite3").write_bytes(b"not a database, but someone's bytes " * 100)
    assert main(["optimize", str(cheap_study), "--out", str(out), "--quiet", "--trials", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "damaged Optuna store" in err and "--no-resume" in err
    s = run_optimization(cheap_study, out, trials=2, resume=False, evaluator=cheap, progress=False,
                         log=lambda m: None)
    assert s.n_complete == 2
    (aside,) = out.glob("optuna.sqlite3.damaged-*")
    assert aside.read_bytes() == b"not a database, but someone's bytes " * 100  # kept, never deleted


def test_nsga2_keeps_infeasible_trials_off_the_front(cheap_study, tmp_path):
    import csv

    cheap_study.write_text(CHEAP.replace('seed = 3', 'seed = 3\nsampler = "nsga2"\npopulation = 4'))
    out = tmp_path / "out"
    s = run_optimization(cheap_study, out, trials=10, evaluator=cheap, progress=False, log=lambda m: None)
    assert s.n_complete == 10
    rows = list(csv.DictReader((out / "pareto.csv").open()))
    assert rows and all(float(r["min_safety_factor"]) >= 2.4 and float(r["bracket_wall_thickness_m"]) < ROM_WALL_LIMIT_M
                        for r in rows)


# ------------------------------------------------------------------------------------------ front and hypervolume
def _union_volume(points: np.ndarray, ref: np.ndarray) -> float:
    """Exact volume of the union of the boxes [p, ref] by inclusion-exclusion."""
    total = 0.0
    for k in range(1, len(points) + 1):
        for combo in itertools.combinations(points, k):
            corner = np.max(combo, axis=0)
            total += (-1) ** (k + 1) * float(np.prod(np.clip(ref - corner, 0, None)))
    return total


@pytest.mark.parametrize("d", [1, 2, 3, 4])
def test_hypervolume_is_the_volume_of_the_union_of_dominated_boxes(d):
    rng = np.random.default_rng(d)
    ref = np.ones(d)
    for _ in range(20):
        P = rng.uniform(0, 1.2, size=(rng.integers(1, 7), d))  # some points beyond the reference
        assert hypervolume(P, ref) == pytest.approx(_union_volume(P, ref), abs=1e-12)


def test_nondominated_ranks_peel_the_fronts():
    F = np.array([[1, 4], [2, 2], [4, 1], [3, 3], [4, 4], [2, 2], [np.nan, 0]], float)
    assert nondominated_ranks(F).tolist() == [0, 0, 0, 1, 2, 0, 3]
    hv = hypervolume_history(F[:6], np.array([True, False, True, True, True, True]))
    assert np.all(np.diff(hv) >= 0) and hv[1] == hv[0] and hv[-1] > hv[2] > 0


# ------------------------------------------------------------------------------------------ the real evaluator
def test_min_wall_is_the_thinnest_wall_or_ligament():
    from kneedesign.params import load_design

    d = load_design("paper")
    assert min_wall_m(d) == pytest.approx(min(d.bracket_wall_thickness_m, d.wheel_rim_thickness_m,
                                              d.bracket_flange_radius_m - d.bracket_bolt_circle_radius_m
                                              - d.bracket_bolt_diameter_m / 2))
    thin = d.with_(bracket_bolt_count=16)  # 16 M4 holes on a 33 mm circle leave 8.9 mm between them
    pitch = 2 * 0.033 * math.sin(math.pi / 16) - 0.004
    assert min_wall_m(thin) == pytest.approx(min(min_wall_m(d), pitch))


def test_screening_budget_stops_refinement_after_level_0():
    import trimesh

    from kneedesign.loads.fea import Region, RegionLoad, converge, tet_mesh

    box = trimesh.creation.box(extents=(0.1, 0.01, 0.01))
    box.apply_translation((0.05, 0, 0))
    root, tip = Region.slab("root", (0, 0, 0), (1, 0, 0), 1e-7), Region.slab("tip", (0.1, 0, 0), (1, 0, 0), 1e-7)
    res = converge(lambda: tet_mesh(box, max_edge_m=0.008), 1.65e9, 0.4, [root], [tip],
                   [{"tip": RegionLoad((0.0, 0.0, -10.0))}], time_budget_s=SCREENING_BUDGET_S)
    assert len(res.levels) == 1 and not res.converged


def test_screening_checks_have_their_own_cache_entries(tmp_path, monkeypatch):
    from kneedesign.fsutil import read_text_input
    from kneedesign.loads.check import cache_key, corner_cases_path
    from kneedesign.optimize.evaluate import screening_corner_file
    from kneedesign.params import load_design

    path = screening_corner_file()
    text = read_text_input(path)
    orig = read_text_input(corner_cases_path())
    assert text.endswith(orig) and text != orig
    d = load_design("paper")
    assert cache_key(d, "bracket", text) != cache_key(d, "bracket", orig)
    assert screening_corner_file() == path  # written once


def test_a_real_trial_records_the_design_hash_mass_checks_and_giim(tmp_path, paper_build):
    """The paper design itself (build cache): trials are reproducible from their parameters (the recorded
    hash is the hash of the baseline with them), the mass is design.json's and a crawl on flat ground has a
    large GIIM."""
    import json

    text = textwrap.dedent("""\
        [study]
        name = "real"
        trials = 1
        finalists = 1
        duration_s = 0.5
        settle_s = 0.1
        [space]
        bracket_material = ["pa12_sls"]
        [objectives]
        added_mass_kg = "min"
        giim_mean_rad = "max"
        [constraints]
        kfe_full_rom = true
        crawl_pose_exists = true
        min_wall_m = 0.0008
        [cases]
        posture = ["crawl"]
        slope_deg = [0]
        """)
    p = tmp_path / "real.toml"
    p.write_text(text)
    out = tmp_path / "out"
    s = run_optimization(p, out, progress=False, log=lambda m: None)
    (t,) = _trials_named(out, "real")
    assert s.n_complete == 1 and s.n_feasible == 1 and t.user_attrs["status"] == "ok"
    j = paper_build.design_json
    assert t.user_attrs["design_hash"] == j["hash"] == parse_spec(text, p).design(t.params).hash
    m = t.user_attrs["metrics"]
    assert m["added_mass_kg"] == pytest.approx(j["mass"]["added_kg"])
    assert m["cog_height_crawl_m"] == pytest.approx(j["cog_height_m"]["crawl"])
    assert 0.5 < m["giim_mean_rad"] < math.pi / 2 and m["cases_failed"] == 0
    sec = t.user_attrs["result"]["seconds"]  # CPU beside wall per phase: the simulation burns CPU, the
    assert sec["sim_cpu_s"] > 0 and sec["build_cpu_s"] > 0  # cached build a little (reading it back)
    assert sec["sim_cpu_s"] <= sec["sim_s"] * (os.cpu_count() or 1) + 0.05  # no more than its threads could
    assert (out / "designs" / j["hash"][:16] / "design.json").is_file()
    assert not [f for f in (out / "designs").iterdir() if f.name.startswith(".")]  # temporary builds removed
    summary = json.loads((out / "finalists.json").read_text())
    (f,) = summary["finalists"]
    assert f["gain_pct"]["added_mass_kg"] == pytest.approx(0.0, abs=1e-9)  # it is the baseline


def _trials_named(out: Path, name: str):
    import optuna

    return optuna.load_study(study_name=name, storage=f"sqlite:///{out / 'optuna.sqlite3'}").get_trials()


# ------------------------------------------------------------------------------------------ the report
def test_report_html_optimisation_section_shows_front_hypervolume_and_finalists(cheap_run, tmp_path):
    """`kneedesign report OUT --html` on an optimisation folder: the finalists with their converged SF and mass
    gain as finalists.json has them, the front with every complete trial, and the hypervolume curve ending where
    the optimiser's own (from Optuna's values) ends."""
    import json
    import re
    import shutil

    import optuna

    _, src = cheap_run
    out = tmp_path / "out"
    shutil.copytree(src, out)
    (out / "study.toml").write_text("# <script>alert(1)</script>\n" + (out / "study.toml").read_text())
    assert main(["report", str(out), "--html"]) == 0
    text = (out / "report.html").read_text()
    assert 'id="optimization"' in text and "Optimisation review: cheap" in text
    assert "<script>alert(1)" not in text  # the study copy is shown as text
    summary = json.loads((out / "finalists.json").read_text())
    assert summary["finalists"]
    for e in summary["finalists"]:
        conv = e["converged"]["min_safety_factor"]
        gain = e["gain_pct"]["added_mass_kg"]
        assert re.search(rf">{e['rank']}</td><td[^>]*>{e['trial']}</td>.*?>{conv:.2f}</td>.*?{gain:+.1f} %", text)
    assert text.count(">dropped</td>") == len(summary["dropped"])
    from kneedesign.optimize.front import hypervolume_history, losses
    from kneedesign.report.optimize import front_figure, hypervolume_figure, read_optimization

    s, rows = read_optimization(out)
    fig, _ = front_figure(s, rows)
    shown = sum(len(t.x) for t in fig.data if t.name in ("feasible", "infeasible"))
    assert shown == N_RUN and len(fig.layout.annotations) == 0  # one panel (no GIIM here), every trial once
    st = optuna.load_study(study_name="cheap", storage=f"sqlite:///{out / 'optuna.sqlite3'}")
    done = [t for t in st.get_trials() if t.state.name == "COMPLETE"]
    want = hypervolume_history(losses(np.array([t.values for t in done]), ["min", "max"]),
                               np.array([all(v <= 0 for v in t.constraints.values()) for t in done]))
    assert hypervolume_figure(s, rows)[2] == pytest.approx(want[-1]) and want[-1] > 0


def test_report_html_optimisation_figures_draw_in_headless_chromium(cheap_run, tmp_path):
    import shutil

    from test_report_html import Chromium  # the report tests' headless browser

    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("chromium is not installed (Debian: apt-get install chromium; .ci/run installs it)")
    _, src = cheap_run
    out = tmp_path / "out"
    shutil.copytree(src, out)
    assert main(["report", str(out), "--html"]) == 0
    b = Chromium(exe)
    try:
        s = b.open((out / "report.html").as_uri())
        assert b.eval(s, "document.body.getAttribute('data-ready')") == "1"
        n = b.eval(s, "document.querySelectorAll('#fig-pareto-front .main-svg .point').length")
        assert n >= N_RUN, n  # every trial drawn (plus the front rings and finalists)
        assert b.eval(s, "document.querySelectorAll('#fig-hypervolume .main-svg .scatterlayer .js-line').length") == 1
        assert b.problems() == []
    finally:
        b.close()


def test_readme_shows_both_designs_with_their_parameters_and_masses(paper_build):
    """The README's table of the shipped bracket (preset `paper`, params.py defaults) and the first print
    (`paper_first_print`): parameters as the presets give them, the default's masses as its build reports them,
    the first print's bracket from its geometry and its added mass from the default's by the difference of every
    knee part (the axle's flats and fillet change the wheel too). The safety factors come from converged checks."""
    from kneedesign.geometry.assembly import build_parts
    from kneedesign.params import load_design

    text = (HERE.parent / "README.md").read_text()
    block = text.split("<!-- designs:start -->")[1].split("<!-- designs:end -->")[0]
    rows = {}
    for line in block.strip().splitlines()[2:]:
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        rows[cells[1].strip("`")] = cells
    assert set(rows) == {"paper", "paper_first_print"}
    bracket_g = {}
    for preset, cells in rows.items():
        d = load_design(preset)
        assert d.shin_tilt_deg == 7.0 and d.knee and d.bracket_material == "pa12_sls"
        want = [f"{1000 * d.bracket_wall_thickness_m:.1f}", f"{1000 * d.bracket_flange_thickness_m:.1f}",
                f"{1000 * d.bracket_fillet_radius_m:.1f}", str(d.bracket_bolt_count),
                f"{1000 * d.bracket_clamp_length_m:.1f}"]
        assert cells[2:7] == want, (preset, cells[2:7], want)
        assert cells[9] == f"{d.bracket_axle_flats_ratio:.2f} / {1000 * d.bracket_axle_fillet_radius_m:.1f} mm"
        bracket_g[preset] = float(cells[7].split()[0])
    parts = paper_build.design_json["mass"]["parts"]
    added_g = 1000 * paper_build.design_json["mass"]["added_kg"]
    assert bracket_g["paper"] == pytest.approx(1000 * parts["knee_bracket"]["mass_kg"], abs=0.05)
    assert float(rows["paper"][8].split()[0]) == pytest.approx(added_g, abs=0.5)
    first = build_parts(load_design("paper_first_print"))
    assert bracket_g["paper_first_print"] == pytest.approx(1000 * first["knee_bracket"].mass_kg, abs=0.05)
    assert set(first) == set(parts)
    differ = 1000 * sum(parts[k]["mass_kg"] - first[k].mass_kg for k in parts)  # per knee
    assert float(rows["paper_first_print"][8].split()[0]) == pytest.approx(added_g - 4 * differ, abs=0.5)


def test_the_summary_finds_a_finalists_growing_peak(tmp_path):
    """The optimiser's summary warns of a finalist whose loadcheck.json marks a growing peak; a missing or
    unreadable file is no warning."""
    import json

    from kneedesign.optimize.cli import _peak_growing

    lc = tmp_path / "loadcheck.json"
    lc.write_text(json.dumps({"mesh": {"peak_growing": {"bracket": True, "shin": False}}}))
    assert _peak_growing(lc)
    lc.write_text(json.dumps({"mesh": {"peak_growing": {"bracket": False, "shin": False}}}))
    assert not _peak_growing(lc)
    lc.write_text("{not json")
    assert not _peak_growing(lc) and not _peak_growing(tmp_path / "absent.json")

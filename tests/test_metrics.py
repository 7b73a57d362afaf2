"""The metric registry drives the engine's metrics, the study store and the README table (kneedesign.metrics)."""

import math
import sqlite3
from pathlib import Path

import pytest

from kneedesign.metrics import METRICS, VALUE_METRICS, aggregate, metric, metrics_markdown
from kneedesign.sim.engine import Case, CaseResult
from kneedesign.studies.store import ResultStore, all_columns
from kneedesign.studies.worker import _clean


def test_readme_metric_table_is_current():
    text = (Path(__file__).resolve().parents[1] / "studies" / "README.md").read_text()
    block = text.split("<!-- metrics:start -->\n", 1)[1].split("\n<!-- metrics:end -->", 1)[0]
    assert block == metrics_markdown(), "studies/README.md metric table is stale: `python -m kneedesign.metrics`"


def test_names_are_unique_and_carry_units():
    names = [m.name for m in METRICS]
    assert len(names) == len(set(names))
    for m in METRICS:
        if m.unit == "rad":
            assert m.name.endswith("_rad") or m.name.endswith("_per_s") or m.name == "reward_mean", m.name
        if m.unit == "m":
            assert m.name.endswith("_m"), m.name
    assert metric("giim_min_rad").label() == "min GIIM [deg]"
    assert metric("cog_height_m").label() == "mean CoG height [m]"
    with pytest.raises(KeyError, match="registered"):
        metric("no_such_metric")


def test_case_result_metrics_follow_the_registry():
    r = CaseResult(case=Case(name="x"), status="ok", values={"giim_min_rad": 0.5, "base_contact": True})
    m = r.metrics()
    assert list(m)[:3] == ["name", "status", "reason"]
    assert set(m) >= {x.name for x in VALUE_METRICS}
    assert m["giim_min_rad"] == 0.5 and m["giim_min_deg"] == pytest.approx(math.degrees(0.5))
    assert m["cog_height_m"] is None  # no value: JSON null, never NaN
    assert r.giim_min_rad == 0.5 and math.isnan(r.cog_height_m) and r.base_contact is True and r.tumbled is False
    with pytest.raises(AttributeError):
        r.no_such_metric  # noqa: B018


def test_store_columns_and_worker_cleaning_come_from_the_registry():
    cols = [n for n, _ in all_columns()]
    for m in METRICS:
        assert m.name in cols, m.name
    cleaned = _clean({"status": "diverged", "reason": "r", "tumbled": True, "slip_m": None})
    assert cleaned["tumbled"] is None and math.isnan(cleaned["slip_m"])
    assert set(cleaned) == {m.name for m in METRICS} | {"retry_on_resume"}


def test_an_old_store_without_the_new_metric_columns_is_still_read(tmp_path):
    # The store as written before the registry: nine metric columns only.
    old_metrics = ("cog_height_m", "giim_min_rad", "giim_mean_rad", "giim_p5_rad", "giam_min", "reward_mean",
                   "base_contact", "tumbled", "slip_m")
    db = tmp_path / "results.sqlite"
    con = sqlite3.connect(db)
    con.execute(f"CREATE TABLE cases (case_id TEXT PRIMARY KEY, design_hash TEXT NOT NULL, status TEXT NOT NULL, "
                f"reason TEXT, {', '.join(old_metrics)})")
    con.execute(f"INSERT INTO cases VALUES ('c1', 'h', 'ok', '', {', '.join(['0.25'] * 6)}, 0, 1, 0.01)")
    con.commit()
    con.close()
    with ResultStore(db) as store:
        (row,) = store.rows()
    assert row["giim_min_rad"] == 0.25 and row["tumbled"] is True and row["base_contact"] is False
    assert math.isnan(row["cmd_lin_err_m_s"]) and math.isnan(row["progress_m_s"])  # added, empty
    # its slip_m was the CoM drift: read as com_drift_m, and the contact slide it did not have is NaN
    assert row["com_drift_m"] == 0.01 and math.isnan(row["slip_m"])


def test_a_store_from_before_the_slip_rename_reads_in_todays_names_also_after_new_rows(tmp_path):
    """slip_m was the CoM drift and contact_slip_m the contact slide; after the rename the old rows read
    com_drift_m / slip_m, rows a resumed sweep adds keep their own values, and reopening changes nothing."""
    db = tmp_path / "results.sqlite"
    con = sqlite3.connect(db)
    con.execute("CREATE TABLE cases (case_id TEXT PRIMARY KEY, design_hash TEXT NOT NULL, status TEXT NOT NULL, "
                "reason TEXT, slip_m REAL, contact_slip_m REAL)")
    con.execute("INSERT INTO cases VALUES ('old', 'h', 'ok', '', 0.3, 0.02)")
    con.execute("INSERT INTO cases VALUES ('bad', 'h', 'diverged', 'x', NULL, NULL)")
    con.commit()
    con.close()
    with ResultStore(db) as store:
        store.add({"case_id": "new", "design_hash": "h", "status": "ok", "reason": "", "slip_m": 0.004,
                   "com_drift_m": 0.25})
    for _ in range(2):  # the upgrade is on read: the same on every opening
        with ResultStore(db) as store:
            rows = {r["case_id"]: r for r in store.rows()}
        assert (rows["old"]["com_drift_m"], rows["old"]["slip_m"]) == (0.3, 0.02)
        assert (rows["new"]["com_drift_m"], rows["new"]["slip_m"]) == (0.25, 0.004)
        assert math.isnan(rows["bad"]["slip_m"]) and math.isnan(rows["bad"]["com_drift_m"])
        assert "contact_slip_m" not in rows["old"]


def test_aggregates():
    assert aggregate(metric("giim_min_rad"), [0.3, None, math.nan, 0.1]) == 0.1
    assert aggregate(metric("giim_mean_rad"), [0.2, 0.4, math.nan]) == pytest.approx(0.3)
    assert aggregate(metric("tumbled"), [True, False, None, False]) == pytest.approx(1 / 3)
    assert aggregate(metric("peak_knee_force_n"), [10.0, 30.0]) == 30.0
    assert math.isnan(aggregate(metric("cog_height_m"), [None, math.nan]))


def test_windowed_min_is_the_mean_of_each_complete_windows_minimum():
    import numpy as np

    from kneedesign.sim.gait import TESTBED_WINDOW_S, windowed_min

    t = np.arange(0.0, 6.0, 0.01)                       # two complete 2.7 s windows and a partial one
    x = np.sin(2 * np.pi * t / 2.7)                    # each complete window holds one full period: min -1
    x[t >= 5.4] = -5.0                                 # the incomplete window is not counted
    assert TESTBED_WINDOW_S == 2.7
    assert windowed_min(t, x) == pytest.approx(-1.0, abs=1e-3)
    x[100] = -3.0                                      # a dip in the first window only
    assert windowed_min(t, x) == pytest.approx((-3.0 - 1.0) / 2, abs=1e-3)
    assert np.isnan(windowed_min(t[:200], x[:200]))   # shorter than one window

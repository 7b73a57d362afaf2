"""The study layer of issue 19: a batch's rows go to the store in one transaction, a case gives the
same row whatever batch it runs in, and the sweep reports where its case time went."""

import sqlite3

import pytest

from kneedesign.studies.runner import run_study
from kneedesign.studies.spec import parse_study
from kneedesign.studies.store import ResultStore

SETTINGS = {"name": '"batching"', "duration_s": 0.6, "sample_hz": 50, "hold_kp_nm_rad": 2000}
CASES = {"posture": '["stand", "crawl"]', "slope_deg": "[0, 25]", "friction": "[0.4, 1.0]",
         "base_mass_delta_kg": "{min = -3.0, max = 3.0}", "seeds": 1}  # masses drawn: mj_setConst per case


def study_text(batch: int) -> str:
    table = lambda d: "".join(f"{k} = {v}\n" for k, v in d.items())  # noqa: E731
    return f"[study]\n{table({**SETTINGS, 'batch_size': batch})}[designs]\npreset = \"paper\"\n[cases]\n{table(CASES)}"


N = 8


def _rows(out):
    con = sqlite3.connect(out / "results.sqlite")
    con.row_factory = sqlite3.Row
    try:
        return {r["case_id"]: {k: r[k] for k in r.keys() if k not in ("wall_s", "finished_at")}
                for r in con.execute("SELECT * FROM cases")}
    finally:
        con.close()


def test_add_many_inserts_a_batch_and_keeps_finished_rows(tmp_path):
    row = lambda cid, **kw: {"case_id": cid, "design_hash": "h", "status": "ok", "com_drift_m": 0.0, **kw}  # noqa: E731 (a row of today's engine)
    with ResultStore(tmp_path / "r.sqlite") as store:
        assert store.add(row("a", slip_m=1.0))
        n = store.add_many([row("a", slip_m=2.0),  # finished: untouched
                            row("b", status="error", retry_on_resume=1), row("c", slip_m=3.0)])
        assert n == 2 and store.count() == 3
        assert store.add_many([row("b", retry_on_resume=0)]) == 1  # a row to retry is replaced
        got = {r["case_id"]: r for r in store.rows()}
        assert got["a"]["slip_m"] == 1.0 and got["b"]["status"] == "ok" and got["c"]["slip_m"] == 3.0
        with pytest.raises(KeyError):
            store.add_many([row("d"), row("e", no_such_column=1)])
        assert store.count() == 3  # the failed batch left nothing behind, not even its first row


@pytest.fixture(scope="module")
def runs(tmp_path_factory, paper_build):
    d = tmp_path_factory.mktemp("batching")
    out = {}
    for batch in (1, N):
        spec = parse_study(study_text(batch), d / f"b{batch}.toml")
        out[batch] = (d / f"out{batch}", run_study(spec, d / f"out{batch}", progress=False, plots=False,
                                                   log=lambda m: None))
    return out


def test_a_case_gives_the_same_row_alone_and_in_a_batch(runs):
    alone, together = _rows(runs[1][0]), _rows(runs[N][0])
    assert len(alone) == N and alone.keys() == together.keys()
    assert all(r["status"] == "ok" for r in alone.values())
    for cid, row in alone.items():
        assert together[cid] == row, cid


def test_the_sweep_reports_where_its_case_time_went(runs):
    out, s = runs[N]
    p = s.profile
    nstep = round(0.6 / 0.002) + 1  # rollout steps per case (the paper MJCF's 2 ms timestep)
    assert p["steps"] == N * nstep
    assert p["batches"] == 2 and p["lanes"] == 2  # at least one batch per lane
    assert p["step_s"] > 0.0 and p["score_s"] > 0.0 and p["store_s"] > 0.0
    assert p["step_s"] + p["score_s"] <= p["batch_s"]  # both inside the batches' wall time
    # the lanes cannot have been busy or idle for longer than they existed
    assert p["batch_s"] + p["store_s"] + p["tail_idle_s"] <= p["lanes"] * s.cases_wall_s * 1.05 + 0.05


CLOSED = {"posture": '["stand"]', "slope_deg": "[0, 25, 40]", "friction": "[0.4, 1.0]", "seeds": 1,
          "base_mass_delta_kg": "{min = -3.0, max = 3.0}", "controller": '["trot"]', "command": "[0.3, 0.0, 0.0]"}


@pytest.fixture(scope="module")
def closed_runs(tmp_path_factory, paper_build):
    d = tmp_path_factory.mktemp("closed")
    table = lambda t: "".join(f"{k} = {v}\n" for k, v in t.items())  # noqa: E731
    out = {}
    for batch in (1, 3):
        settings = {**SETTINGS, "name": '"closed"', "duration_s": 0.4, "batch_size": batch}
        text = f"[study]\n{table(settings)}[designs]\npreset = \"paper\"\n[cases]\n{table(CLOSED)}"
        spec = parse_study(text, d / f"c{batch}.toml")
        out[batch] = (d / f"out{batch}", run_study(spec, d / f"out{batch}", progress=False, plots=False,
                                                   log=lambda m: None))
    return out


def test_a_closed_loop_case_gives_the_same_row_alone_and_in_a_batch_of_three(closed_runs):
    """The trot's rows of six robots (slopes to 40 deg, masses drawn) run one per batch and three per batch:
    identical to the bit (an observation built with BLAS's matrix product rounded a row differently in a
    batch of three, which changed the run)."""
    alone, together = _rows(closed_runs[1][0]), _rows(closed_runs[3][0])
    assert len(alone) == 6 and alone.keys() == together.keys()
    assert all(r["status"] == "ok" for r in alone.values())
    for cid, row in alone.items():
        assert together[cid] == row, cid


def test_a_closed_loop_sweep_reports_its_controller_and_observation_time(closed_runs):
    p = closed_runs[3][1].profile
    assert p["controller_s"] > 0.0 and p["observe_s"] > 0.0 and p["setup_s"] > 0.0
    assert p["step_s"] + p["score_s"] + p["controller_s"] + p["observe_s"] <= p["batch_s"]

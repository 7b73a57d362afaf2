"""Design-sweep studies end to end on a small study: store, CSV, plots, physics, resume after SIGKILL,
lock, changed definitions and the Dask path (tiny durations)."""

import csv
import math
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time

import pytest

from kneedesign.cli import main
from kneedesign.studies.runner import run_study
from kneedesign.studies.store import OutLock, SweepLockError

SMALL = textwrap.dedent("""\
    [study]
    name = "small"
    duration_s = 1.0
    sample_hz = 50
    batch_size = 4
    hold_kp_nm_rad = 2000

    [designs]
    preset = "paper"

    [cases]
    posture = ["stand", "crawl"]
    slope_deg = [0, 30]
    friction = [0.3, 1.0]
    """)
N_SMALL = 2 * 2 * 2
VOLATILE = ("wall_s", "finished_at")


def rows_of(out):
    con = sqlite3.connect(out / "results.sqlite")
    con.row_factory = sqlite3.Row
    try:
        return {r["case_id"]: dict(r) for r in con.execute("SELECT * FROM cases")}
    finally:
        con.close()


@pytest.fixture(scope="module")
def small(tmp_path_factory, paper_build):
    d = tmp_path_factory.mktemp("small")
    study = d / "small.toml"
    study.write_text(SMALL)
    out = d / "out"
    assert main(["sweep", str(study), "--out", str(out), "--quiet"]) == 0
    return study, out, rows_of(out)


def test_small_study_end_to_end(small):
    study, out, rows = small
    assert len(rows) == N_SMALL
    assert all(r["status"] == "ok" for r in rows.values()), [r["reason"] for r in rows.values()]
    with open(out / "results.csv") as fh:
        csv_rows = list(csv.DictReader(fh))
    assert len(csv_rows) == N_SMALL and len({r["case_id"] for r in csv_rows}) == N_SMALL
    assert set(r["case_id"] for r in csv_rows) == set(rows)
    for col in ("shin_tilt_deg", "wheel_radius_m", "posture", "slope_deg", "friction", "base_mass_delta_kg",
                "heading_deg", "seed", "status", "cog_height_m", "giim_min_rad", "giim_mean_rad", "giim_p5_rad",
                "giam_min", "reward_mean", "base_contact", "tumbled", "com_drift_m", "wall_s"):
        assert col in csv_rows[0]
    assert (out / "study.toml").read_text() == study.read_text()
    for png in ("cog_vs_giim.png", "giim_vs_slope.png"):
        assert (out / "plots" / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_physical_sanity(small):
    _, _, rows = small
    rs = list(rows.values())
    for r in rs:
        if r["slope_deg"] == 0:  # flat ground: no slip, no failure, positive margin
            assert r["com_drift_m"] < 0.01 and not r["base_contact"] and not r["tumbled"] and r["giim_min_rad"] > 0, r
    for r in rs:  # 30 deg is beyond atan(0.3) = 16.7 deg: the robot slides
        if r["slope_deg"] == 30 and r["friction"] == 0.3:
            assert r["com_drift_m"] > 0.05, r
    by = {(r["posture"], r["slope_deg"], r["friction"]): r for r in rs}
    for (posture, slope, mu), r in by.items():
        if posture == "crawl":  # crawl CoG below stand for the same slope and friction
            assert r["cog_height_m"] < by[("stand", slope, mu)]["cog_height_m"] - 0.2
    # below atan(mu) (30 deg < 45 deg) the crawling robot on its knees holds
    assert by[("crawl", 30.0, 1.0)]["com_drift_m"] < 0.05


def test_rerun_skips_finished_and_report(small, capsys):
    study, out, rows = small
    assert main(["sweep", str(study), "--out", str(out), "--quiet", "--no-plots"]) == 0
    assert "(8 resumed, 0 run" in capsys.readouterr().out
    assert rows_of(out) == rows  # nothing rewritten
    assert main(["report", str(out)]) == 0
    text = capsys.readouterr().out
    assert "paper" in text and "crawl" in text and "stand" in text


def test_changed_definition_exits_2_unless_no_resume(small, tmp_path, capsys):
    study, out, _ = small
    out2 = tmp_path / "out"
    assert main(["sweep", str(study), "--out", str(out2), "--quiet", "--no-plots"]) == 0
    changed = tmp_path / "changed.toml"
    changed.write_text(SMALL.replace("slope_deg = [0, 30]", "slope_deg = [0]"))
    assert main(["sweep", str(changed), "--out", str(out2), "--quiet"]) == 2
    assert "differs" in capsys.readouterr().err
    assert len(rows_of(out2)) == N_SMALL  # untouched
    assert main(["sweep", str(changed), "--out", str(out2), "--quiet", "--no-resume", "--no-plots"]) == 0
    assert len(rows_of(out2)) == N_SMALL // 2


def test_concurrent_run_is_refused(small, tmp_path, capsys):
    study, _, _ = small
    out = tmp_path / "locked"
    with OutLock(out):
        with pytest.raises(SweepLockError, match="another sweep"):
            run_study(study, out, progress=False)
        assert main(["sweep", str(study), "--out", str(out), "--quiet"]) == 2
    assert "another sweep" in capsys.readouterr().err
    assert not (out / "results.sqlite").exists()


KILL = textwrap.dedent("""\
    [study]
    name = "kill"
    duration_s = 0.5
    sample_hz = 50
    settle_s = 0.1
    batch_size = 2
    hold_kp_nm_rad = 2000

    [designs]
    preset = "paper"

    [cases]
    posture = ["stand", "crawl"]
    slope_deg = [0, 10, 20, 30]
    friction = [0.5, 1.0]
    seeds = 2
    """)
N_KILL = 2 * 4 * 2 * 2


def test_sigkill_then_resume_loses_nothing(tmp_path, paper_build):
    study = tmp_path / "kill.toml"
    study.write_text(KILL)
    out = tmp_path / "out"
    cmd = [sys.executable, "-c", "import sys; from kneedesign.cli import main; sys.exit(main(sys.argv[1:]))",
           "sweep", str(study), "--out", str(out), "--quiet", "--no-plots", "--threads", "1"]
    proc = subprocess.Popen(cmd, env=dict(os.environ), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    db = out / "results.sqlite"
    n = 0
    deadline = time.monotonic() + 120
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if db.is_file():
                try:
                    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=0.1)
                    n = con.execute("SELECT COUNT(*) FROM cases").fetchone()[0]
                    con.close()
                except sqlite3.OperationalError:
                    n = 0
                if n >= 2:
                    break
            time.sleep(0.01)
        assert proc.poll() is None, proc.stderr.read().decode()
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
        proc.stderr.close()
    before = rows_of(out)
    assert 2 <= len(before) < N_KILL  # killed mid-sweep
    s = run_study(study, out, progress=False, plots=False)
    assert s.n_skipped == len(before) and s.n_run == N_KILL - len(before)
    after = rows_of(out)
    assert len(after) == N_KILL
    con = sqlite3.connect(db)
    assert con.execute("SELECT COUNT(*), COUNT(DISTINCT case_id) FROM cases").fetchone() == (N_KILL, N_KILL)
    con.close()
    for cid, row in before.items():
        assert after[cid] == row  # untouched, wall time and finish stamp included


def same_rows(a: dict, b: dict) -> None:
    assert set(a) == set(b)
    for cid, ra in a.items():
        for k, v in ra.items():
            if k in VOLATILE:
                continue
            if isinstance(v, float) and math.isnan(v):
                assert math.isnan(b[cid][k]), k
            else:
                assert b[cid][k] == v, (k, v, b[cid][k])


def test_worker_processes_give_the_same_rows(small, tmp_path):
    study, _, rows = small
    s = run_study(study, tmp_path / "w2", workers=2, progress=False, plots=False)
    assert s.n_run == N_SMALL
    same_rows(rows, rows_of(tmp_path / "w2"))


def test_dask_path_gives_the_same_rows(small, tmp_path):
    distributed = pytest.importorskip("distributed")
    study, out, rows = small
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None,
                                  protocol="tcp://") as cluster:
        s = run_study(study, tmp_path / "dask", scheduler=cluster.scheduler_address, progress=False, plots=False)
    assert s.n_run == N_SMALL
    same_rows(rows, rows_of(tmp_path / "dask"))


def test_batches_are_dealt_evenly_and_cover_every_case():
    from kneedesign.studies.runner import _deal

    items = [("stand", k) for k in range(8)] + [("crawl", k) for k in range(8)]
    for batch_size, slots in ((8, 2), (3, 2), (16, 4), (100, 1), (1, 2), (6, 2), (4, 3)):
        batches = _deal(items, batch_size, slots)
        flat = sorted(x for b in batches for x in b)
        assert flat == sorted(items)  # each case exactly once
        assert max(len(b) for b in batches) <= batch_size
        assert len(batches) >= min(len(items), slots)
        # lanes finish together: as many batches per lane (16 cases by 6 were 3 batches, 2 on one lane of 2)
        assert len(batches) % slots == 0
        assert max(len(b) for b in batches) - min(len(b) for b in batches) <= 1
    assert len(_deal(items[:3], 1, 2)) == 3  # fewer items than a multiple of lanes: one each, not empty batches
    # Postures are mixed: with two batches each gets half of the stand and half of the crawl cases.
    for b in _deal(items, 8, 2):
        assert sum(p == "crawl" for p, _ in b) == 4
    # Few cases, more lanes than batches of batch_size: still one batch per lane.
    assert len(_deal(items[:4], 8, 2)) == 2 and _deal([], 8, 2) == []


def test_worker_processes_give_mkl_their_share_of_the_cores_unless_the_user_set_it(monkeypatch):
    """Two worker processes each gave MKL (the FEA's PARDISO) every core: 4 solver threads on 2 cores. The pool's
    initializer sets MKL_NUM_THREADS to the worker's share before MKL loads; a value the user exported stays."""
    from kneedesign.studies.runner import Executor

    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    ex = Executor(2, None, None, None)
    try:
        assert ex.submit(os.getenv, "MKL_NUM_THREADS").result() == str(ex.nthread)
    finally:
        ex.close()
    monkeypatch.setenv("MKL_NUM_THREADS", "3")
    ex = Executor(2, None, None, None)
    try:
        assert ex.submit(os.getenv, "MKL_NUM_THREADS").result() == "3"
    finally:
        ex.close()

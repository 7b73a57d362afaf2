"""Nothing a user owns is lost (issue 12, part 2): `build --out` keeps files it did not write, the build
cache never serves a damaged or half-replaced entry, a damaged results store or load-check cache is
detected, failed sweep rows from a bad build are retried on resume, and killed runs' temporaries go."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from kneedesign.cli import main
from test_studies import KILL, rows_of


def run(args, cwd):
    return subprocess.run([sys.executable, "-m", "kneedesign.cli", *args], cwd=cwd, capture_output=True, text=True,
                          env=dict(os.environ))


def one_line(stderr: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


def snapshot(folder: Path) -> dict[str, str]:
    """{relative path: sha256} of every file below folder."""
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def same_build(a: dict[str, str], b: dict[str, str], folder_a: Path, folder_b: Path) -> None:
    """Two snapshots are the same build: every file equal, design.json equal as JSON (its key order
    differs between a fresh and a cached decomposition) and the manifests equal but for its hash."""
    assert set(a) == set(b)
    differ = {k for k in a if a[k] != b[k]}
    assert differ <= {"design.json", "build-manifest.json"}, differ
    for f in differ:
        ja, jb = (json.loads((d / f).read_text()) for d in (folder_a, folder_b))
        if f == "build-manifest.json":
            ja["files"].pop("design.json"), jb["files"].pop("design.json")
        assert ja == jb, f


# ------------------------------------------------------------------------------------ build --out
def test_build_into_a_user_folder_refuses_then_keeps_the_user_file_byte_identical(tmp_path, paper_build):
    # the repro: design.toml inside --out vanished
    proj = tmp_path / "proj"
    proj.mkdir()
    cfg = proj / "design.toml"
    cfg.write_bytes(b"shin_tilt_deg = 7  # the paper's tilt\n")
    before = cfg.read_bytes()
    r = run(["build", "--config", str(cfg), "--out", str(proj), "--no-render", "--quiet"], cwd=tmp_path)
    assert r.returncode == 2
    line = one_line(r.stderr)
    assert f"--out {proj}" in line and "not empty" in line and "--force" in line
    assert [p.name for p in proj.iterdir()] == ["design.toml"] and cfg.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["proj"]  # nothing written beside it either

    r = run(["build", "--config", str(cfg), "--out", str(proj), "--no-render", "--quiet", "--force"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert cfg.read_bytes() == before
    assert json.loads((proj / "design.json").read_text())["hash"] == paper_build.design_json["hash"]
    # now a previous build output: a rebuild needs no --force and still keeps the user's file
    r = run(["build", "--config", str(cfg), "--out", str(proj), "--no-render", "--quiet"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert cfg.read_bytes() == before
    man = json.loads((proj / "build-manifest.json").read_text())
    assert "design.toml" not in man["files"]
    assert set(man["files"]) == set(snapshot(proj)) - {"design.toml", "build-manifest.json"}
    assert not [p for p in proj.rglob(".*")]  # no temporaries left


def test_build_out_a_file_is_refused_and_the_file_kept(tmp_path):
    f = tmp_path / "afile.txt"
    f.write_bytes(b"x\n")
    r = run(["build", "--out", str(f), "--no-render", "--quiet"], cwd=tmp_path)
    assert r.returncode == 2
    assert "afile.txt" in one_line(r.stderr) and "not a folder" in r.stderr
    assert f.is_file() and f.read_bytes() == b"x\n"
    r = run(["build", "--out", str(f), "--no-render", "--quiet", "--force"], cwd=tmp_path)
    assert r.returncode == 2 and f.read_bytes() == b"x\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile.txt"]


def test_rebuild_replaces_only_the_previous_builds_files(tmp_path, paper_build, stock_build):
    out = tmp_path / "out"
    assert main(["build", "--out", str(out), "--no-render", "--quiet"]) == 0
    (out / "notes.txt").write_bytes(b"my notes\n")
    (out / "meshes" / "my_part.stl").write_bytes(b"solid mine\nendsolid mine\n")
    (out / "drafts").mkdir()
    # stock: no knee parts, so the paper build's knee meshes are the previous build's files to remove
    assert main(["build", "--preset", "stock", "--out", str(out), "--no-render", "--quiet"]) == 0
    assert (out / "notes.txt").read_bytes() == b"my notes\n"
    assert (out / "meshes" / "my_part.stl").read_bytes() == b"solid mine\nendsolid mine\n"
    assert (out / "drafts").is_dir()
    assert not (out / "meshes" / "knee_wheel.stl").exists() and not (out / "collision").exists()
    assert json.loads((out / "design.json").read_text())["hash"] == stock_build.design_json["hash"]
    files = snapshot(out)
    want = snapshot(stock_build.out_dir)
    assert {k: v for k, v in files.items() if k in want} == want  # the stock build, file for file
    assert set(files) - set(want) == {"notes.txt", "meshes/my_part.stl"}


def test_a_changed_build_file_is_replaced_only_with_force(tmp_path, paper_build, capsys):
    out = tmp_path / "out"
    assert main(["build", "--out", str(out), "--no-render", "--quiet"]) == 0
    urdf = out / paper_build.design_json["files"]["urdf"]
    urdf.write_text(urdf.read_text() + "<!-- my edit -->\n")
    edited = urdf.read_bytes()
    capsys.readouterr()
    assert main(["build", "--out", str(out), "--no-render", "--quiet"]) == 2
    assert "was changed since the build wrote it" in one_line(capsys.readouterr().err)
    assert urdf.read_bytes() == edited
    assert main(["build", "--out", str(out), "--no-render", "--quiet", "--force"]) == 0
    same_build(snapshot(out), snapshot(paper_build.out_dir), out, paper_build.out_dir)


def test_force_never_overwrites_a_file_the_build_did_not_write(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "design.json").write_text('{"mine": true}\n')
    assert main(["build", "--out", str(out), "--no-render", "--quiet", "--force"]) == 2
    assert "design.json was not written by a build" in one_line(capsys.readouterr().err)
    assert (out / "design.json").read_text() == '{"mine": true}\n'
    assert [p.name for p in out.iterdir()] == ["design.json"]


def test_a_build_of_older_kneedesign_is_recognised_by_its_design_json(tmp_path, paper_build, capsys):
    """Folders built before the manifest existed: alone they are rebuilt in place; beside a user's file
    they need --force, and the user's file stays."""
    old = tmp_path / "old"
    subprocess.run(["cp", "-a", str(paper_build.out_dir), str(old)], check=True)
    (old / "build-manifest.json").unlink()
    assert main(["build", "--out", str(old), "--no-render", "--quiet"]) == 0
    same_build(snapshot(old), snapshot(paper_build.out_dir), old, paper_build.out_dir)
    (old / "build-manifest.json").unlink()
    (old / "notes.txt").write_text("mine\n")
    capsys.readouterr()
    assert main(["build", "--out", str(old), "--no-render", "--quiet"]) == 2
    assert "older kneedesign and other files (e.g. notes.txt)" in one_line(capsys.readouterr().err)
    assert main(["build", "--out", str(old), "--no-render", "--quiet", "--force"]) == 0
    assert (old / "notes.txt").read_text() == "mine\n"
    assert set(snapshot(old)) == set(snapshot(paper_build.out_dir)) | {"notes.txt"}


def test_the_working_directory_is_never_an_out_folder(tmp_path):
    (tmp_path / "keep.txt").write_text("x")
    for extra in ([], ["--force"]):
        r = run(["build", "--out", ".", "--no-render", "--quiet", *extra], cwd=tmp_path)
        assert r.returncode == 2 and "working directory" in one_line(r.stderr)
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"]


# ------------------------------------------------------------------------------------ build cache
def _entry(design, render=False):
    from kneedesign.build import _cache_entry

    return _cache_entry(design, render)


@pytest.mark.parametrize("damaged", ["meshes/knee_wheel.stl", "design.json"])
def test_a_truncated_cache_file_is_rebuilt_with_a_one_line_warning(tmp_path, paper_build, damaged):
    from kneedesign.params import load_design

    entry = _entry(load_design("paper"))
    before = tmp_path / "before"
    subprocess.run(["cp", "-a", str(entry), str(before)], check=True)
    good = snapshot(before)
    same_build(good, snapshot(paper_build.out_dir), before, paper_build.out_dir)  # the entry holds the build
    size = (entry / damaged).stat().st_size
    os.truncate(entry / damaged, 100)
    out = tmp_path / "x"
    r = run(["build", "--tilt", "7", "--out", str(out), "--no-render", "--quiet"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    line = one_line(r.stderr)
    assert line.startswith("warning:") and str(entry) in line and damaged in line and "rebuilding" in line
    assert (out / damaged).stat().st_size == size
    same_build(snapshot(out), good, out, before)  # builds are deterministic: the rebuild is the same build
    assert snapshot(entry) == snapshot(out)  # and the entry is whole again


def test_cache_entry_without_manifest_or_with_a_bad_file_is_not_served(tmp_path, paper_build, capsys):
    from kneedesign.build import _read_cache, read_build
    from kneedesign.fsutil import DamagedTree
    from kneedesign.params import load_design

    d = load_design("paper")
    src = paper_build.out_dir
    entry = tmp_path / "entry"
    subprocess.run(["cp", "-a", str(src), str(entry)], check=True)
    report, data = read_build(entry, d.hash)
    assert report == paper_build.design_json and set(data) == set(snapshot(src))
    with pytest.raises(DamagedTree, match="not 00000000"):
        read_build(entry, "0" * 64)
    stl = entry / "meshes" / "shin.stl"
    b = bytearray(stl.read_bytes())
    b[-1] ^= 1  # same size, one bit off
    stl.write_bytes(bytes(b))
    with pytest.raises(DamagedTree, match="meshes/shin.stl: content differs"):
        read_build(entry, d.hash)
    (entry / "build-manifest.json").unlink()
    with pytest.raises(DamagedTree, match="no build-manifest.json"):
        read_build(entry, d.hash)
    capsys.readouterr()
    assert _read_cache(entry, d) is None
    assert "damaged (no build-manifest.json); rebuilding" in one_line(capsys.readouterr().err)
    assert _read_cache(tmp_path / "absent", d) is None and capsys.readouterr().err == ""


REPLACER = textwrap.dedent("""\
    import shutil, sys, time
    from pathlib import Path
    from kneedesign.fsutil import publish_dir, temp_dir_beside
    entry, versions, seconds = Path(sys.argv[1]), sys.argv[2:4], float(sys.argv[4])
    n, t_end = 0, time.monotonic() + seconds
    while time.monotonic() < t_end:
        tmp = temp_dir_beside(entry)
        shutil.copytree(versions[n % 2], tmp, dirs_exist_ok=True)
        publish_dir(tmp, entry)  # replaces the entry every time: old aside, new in, old deleted
        n += 1
    print(n)
    """)


def test_readers_see_the_old_or_the_new_entry_while_another_process_replaces_it(tmp_path, paper_build):
    """The issue measured 2 of 14 builds failing with shutil.Error while another process replaced the entry."""
    from kneedesign.build import MANIFEST, build_design, read_build, verified_build
    from kneedesign.fsutil import publish_dir, temp_dir_beside, write_manifest
    from kneedesign.params import load_design

    d = load_design("paper")
    entry = _entry(d)
    versions = []
    for k in (0, 1):  # two complete versions that differ, so a mix of the two would show
        v = tmp_path / f"v{k}"
        subprocess.run(["cp", "-a", str(entry), str(v)], check=True)
        j = json.loads((v / "design.json").read_text())
        (v / "design.json").write_text(json.dumps({**j, "version_marker": k}, indent=2) + "\n")
        (v / MANIFEST).unlink()
        man = json.loads((entry / MANIFEST).read_text())
        write_manifest(v, MANIFEST, {k_: man[k_] for k_ in man if k_ != "files"})
        versions.append(snapshot(v))
    def put(src):
        tmp = temp_dir_beside(entry)
        shutil.copytree(src, tmp, dirs_exist_ok=True)
        publish_dir(tmp, entry)

    subprocess.run(["cp", "-a", str(entry), str(tmp_path / "orig")], check=True)
    put(tmp_path / "v0")
    proc = subprocess.Popen([sys.executable, "-c", REPLACER, str(entry), str(tmp_path / "v0"), str(tmp_path / "v1"),
                             "60"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = {0: 0, 1: 0}
    try:
        t_end = time.monotonic() + 3.0
        # 3 s of reads, longer (up to 60 s) until both versions were seen: on a loaded machine the replacer can
        # take seconds to start
        while time.monotonic() < t_end or (min(seen.values()) == 0 and time.monotonic() < t_end + 57.0):
            report, data = read_build(entry, d.hash)
            got = {k: hashlib.sha256(b).hexdigest() for k, b in data.items()}
            assert got in versions  # one whole version, never a mix
            seen[report["version_marker"]] += 1
        outs = []
        for i in range(4):  # whole builds served from the entry while it is replaced
            res = build_design(d, tmp_path / f"out{i}", progress=False, render=False)
            assert verified_build(res.out_dir, d.hash) is not None
            outs.append(res.from_cache)
    finally:
        proc.kill()
        _, err = proc.communicate()
        put(tmp_path / "orig")  # the session's cache entry as it was
    assert "Traceback" not in err, err
    assert seen[0] > 0 and seen[1] > 0, seen  # the reads overlapped replacements of both kinds
    assert any(outs)


# ------------------------------------------------------------------------------------ studies
# the SIGKILL study of test_studies.py cut to one slope and friction, 2 cases of 0.5 s
TINY = (KILL.replace('name = "kill"', 'name = "tiny"').replace("slope_deg = [0, 10, 20, 30]", "slope_deg = [0]")
        .replace("friction = [0.5, 1.0]", "friction = [1.0]").replace("seeds = 2\n", ""))


@pytest.fixture
def tiny(tmp_path, paper_build):
    study = tmp_path / "tiny.toml"
    study.write_text(TINY)
    return study, tmp_path / "out"


def test_rows_that_failed_on_a_bad_build_are_retried_on_resume(tiny, monkeypatch):
    import kneedesign.build as build
    from kneedesign.studies.runner import run_study

    study, out = tiny
    real = build.build_design

    def unreadable_cache(*a, **k):
        raise OSError("[Errno 5] Input/output error: 'builds/…/meshes/knee_wheel.stl'")

    monkeypatch.setattr(build, "build_design", unreadable_cache)
    s = run_study(study, out, progress=False, plots=False)
    assert s.n_failed == 2
    first = rows_of(out)
    assert {r["status"] for r in first.values()} == {"error"}
    assert all(r["reason"].startswith("build failed: OSError") for r in first.values())
    monkeypatch.setattr(build, "build_design", real)  # the cause is gone
    s = run_study(study, out, progress=False, plots=False)
    assert (s.n_skipped, s.n_run, s.n_failed) == (0, 2, 0)
    second = rows_of(out)
    assert set(second) == set(first) and {r["status"] for r in second.values()} == {"ok"}
    assert {r.get("retry_on_resume") for r in first.values()} == {1}
    s = run_study(study, out, progress=False, plots=False)
    assert (s.n_skipped, s.n_run) == (2, 0) and rows_of(out) == second  # ok rows are never rewritten


def test_a_design_that_is_not_buildable_is_not_retried(tiny, monkeypatch):
    import kneedesign.build as build
    from kneedesign.errors import GeometryError
    from kneedesign.studies.runner import run_study

    study, out = tiny

    def bad(*a, **k):
        raise GeometryError("knee_wheel is not a valid manifold")

    monkeypatch.setattr(build, "build_design", bad)
    run_study(study, out, progress=False, plots=False)
    s = run_study(study, out, progress=False, plots=False)
    assert (s.n_skipped, s.n_run) == (2, 0)


def test_retry_rule_of_the_store(tmp_path):
    """Rows of older kneedesign (no retry_on_resume) whose build or model failed are retried as well; the
    replacement is the only rewrite of a stored row."""
    from kneedesign.studies.store import ResultStore

    with ResultStore(tmp_path / "r.sqlite") as s:
        base = {"design_hash": "h", "status": "error"}
        s.add({**base, "case_id": "model", "reason": "model: ValueError: mesh file too small", "retry_on_resume": None})
        s.add({**base, "case_id": "json", "reason": "build failed: JSONDecodeError: Expecting value"})
        s.add({**base, "case_id": "geom", "reason": "build failed: GeometryError: not a manifold"})
        s.add({**base, "case_id": "case", "reason": "posture 'crawl' is not available", "retry_on_resume": 0})
        s.add({**base, "case_id": "died", "reason": "worker process died", "retry_on_resume": 1})
        s.add({"case_id": "ok", "design_hash": "h", "status": "ok", "reason": "", "retry_on_resume": 0})
        assert s.retry_ids() == {"model", "json", "died"}
        assert s.finished_ids() == {"geom", "case", "ok"}
        assert s.add({"case_id": "model", "design_hash": "h", "status": "ok", "reason": "", "retry_on_resume": 0})
        assert not s.add({"case_id": "ok", "design_hash": "h", "status": "error", "reason": "x"})
        assert not s.add({"case_id": "geom", "design_hash": "h", "status": "ok", "reason": ""})
        rows = {r["case_id"]: r for r in s.rows()}
        assert rows["model"]["status"] == "ok" and rows["ok"]["status"] == "ok" and rows["geom"]["status"] == "error"


def test_a_damaged_design_build_in_out_is_rebuilt_not_simulated(tiny):
    study, out = tiny
    assert main(["sweep", str(study), "--out", str(out), "--quiet", "--no-plots"]) == 0
    (d,) = (out / "designs").iterdir()
    mesh = d / "meshes" / "knee_wheel.stl"
    good = mesh.read_bytes()
    os.truncate(mesh, 100)
    assert main(["sweep", str(study), "--out", str(out), "--quiet", "--no-plots", "--no-resume"]) == 0
    assert {r["status"] for r in rows_of(out).values()} == {"ok"}
    assert mesh.read_bytes() == good


def _damaged_stores(tmp_path):
    from kneedesign.studies.store import ResultStore

    rnd = tmp_path / "random.sqlite"
    rnd.write_bytes(np.random.default_rng(0).bytes(64_000))
    big = tmp_path / "big.sqlite"
    with ResultStore(big) as s:
        for i in range(600):
            s.add({"case_id": f"{i:064d}", "design_hash": "h" * 64, "status": "error", "reason": "r" * 100})
    assert big.stat().st_size > 100_000
    os.truncate(big, 50_000)
    return {"random bytes": rnd.read_bytes(), "truncated to 50 kB": big.read_bytes()}


def test_a_damaged_results_store_exits_2_in_one_line_and_no_resume_moves_it_aside(tiny, capsys):
    study, out = tiny
    for kind, damaged in _damaged_stores(out.parent).items():
        if out.exists():
            subprocess.run(["rm", "-rf", str(out)], check=True)
        out.mkdir()
        db = out / "results.sqlite"
        db.write_bytes(damaged)
        capsys.readouterr()
        for args in (["sweep", str(study), "--out", str(out), "--quiet"], ["report", str(out)],
                     ["sweep", str(study), "--out", str(out), "--dry-run"]):
            assert main(args) == 2, (kind, args)
            line = one_line(capsys.readouterr().err)
            assert str(db) in line and "damaged" in line and "--no-resume" in line, (kind, line)
            assert db.read_bytes() == damaged
        assert main(["sweep", str(study), "--out", str(out), "--quiet", "--no-plots", "--no-resume"]) == 0, kind
        err = capsys.readouterr().err
        assert "damaged" in err and "moved it aside to results.sqlite.damaged-" in err, err
        (aside,) = out.glob("results.sqlite.damaged-*")
        assert aside.read_bytes() == damaged  # never deleted
        assert len(rows_of(out)) == 2
        assert main(["report", str(out), "--no-plots"]) == 0


# ------------------------------------------------------------------------------------ temporaries
KILLED = textwrap.dedent("""\
    import os, signal, sys
    from pathlib import Path
    from kneedesign.fsutil import temp_dir_beside, temp_file_beside
    out = Path(sys.argv[1])
    d = temp_dir_beside(out / "designs" / "d000-paper-12345678")
    (d / "design.json").write_text("{}")
    temp_file_beside(out / "plots" / "cog_vs_giim.png").write_bytes(b"half a png")
    temp_file_beside(out / "results.csv")
    print(d, flush=True)
    os.kill(os.getpid(), signal.SIGKILL)
    """)


def test_temporaries_of_killed_runs_are_cleaned_up_and_nothing_else(tiny):
    from kneedesign.fsutil import temp_dir_beside

    study, out = tiny
    r = subprocess.run([sys.executable, "-c", KILLED, str(out)], capture_output=True, text=True)
    assert r.returncode == -signal.SIGKILL
    dead = [p for p in out.rglob(".*")]
    assert len(dead) >= 3 and Path(r.stdout.strip()) in dead
    alive = temp_dir_beside(out / "designs" / "d001-paper-87654321")  # this process: alive
    mine = [out / "plots" / ".my.tmp", out / "designs" / ".d000-notes.tmp-1", out / ".hidden"]
    for p in mine:  # the user's files, some with names like temporaries
        p.write_text("mine")
    assert main(["sweep", str(study), "--out", str(out), "--quiet"]) == 0
    assert not [p for p in dead if p.exists()]
    assert alive.is_dir() and all(p.read_text() == "mine" for p in mine)
    assert (out / "plots" / "cog_vs_giim.png").read_bytes()[:4] == b"\x89PNG"


def test_build_cleans_the_temporaries_of_a_killed_build_beside_its_out(tmp_path, paper_build):
    script = ("import os, signal, sys; from pathlib import Path; from kneedesign.fsutil import temp_dir_beside;"
              "t = temp_dir_beside(Path(sys.argv[1])); (t / 'meshes').mkdir(); print(t, flush=True);"
              "os.kill(os.getpid(), signal.SIGKILL)")
    out = tmp_path / "b"
    r = subprocess.run([sys.executable, "-c", script, str(out)], capture_output=True, text=True)
    stale = Path(r.stdout.strip())
    assert stale.is_dir() and stale.parent == tmp_path
    assert main(["build", "--out", str(out), "--no-render", "--quiet"]) == 0
    assert not stale.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["b"]


# ------------------------------------------------------------------------------------ load check cache
def _tiny_unit():
    """A one-element UnitStresses with one load region (what the cache stores, small)."""
    from kneedesign.loads import fea

    rng = np.random.default_rng(7)
    nodes = np.array([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]], float)
    return fea.UnitStresses(nodes, np.array([[0, 1, 2, 3]]), ("wheel",), np.zeros((1, 3)),
                            rng.normal(0, 1e5, (6, 1, 4, 6)).astype(np.float32).astype(float), np.zeros(1, bool),
                            0.001)


DAMAGE = {
    "truncated": lambda p: os.truncate(p, p.stat().st_size // 3),
    "PK but no zip": lambda p: p.write_bytes(b"PK\x03\x04" + bytes(200)),
    "random bytes": lambda p: p.write_bytes(np.random.default_rng(1).bytes(5000)),
    "arrays that do not fit": lambda p: np.savez(p, nodes_m=np.zeros((4, 3)), tets=np.array([[0, 1, 2, 9]]),
                                                 region_names=np.array(["wheel"]), region_centroids_m=np.zeros((1, 3)),
                                                 unit_stress_pa=np.zeros((6, 1, 4, 6), np.float32),
                                                 excluded=np.zeros(1, bool), singular_radius_m=0.001),
}


@pytest.fixture(scope="module")
def knee_setup_paper():
    from kneedesign.loads.check import knee_setup
    from kneedesign.params import load_design

    return knee_setup(load_design())


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_a_damaged_load_check_cache_is_recomputed_with_a_warning(tmp_path, monkeypatch, capsys, damage,
                                                                knee_setup_paper):
    """The issue: a truncated `*-bracket.npz` gave a zipfile.BadZipFile traceback on every run."""
    from kneedesign.loads import check, fea

    monkeypatch.setenv("KNEEDESIGN_CACHE", str(tmp_path))
    unit = _tiny_unit()
    solves = []

    def solve(*a, **k):  # the FEA itself is tested in test_fea.py; here only whether it runs again
        solves.append(1)
        return fea.Converged(None, unit, [fea.ConvergenceLevel(1, 30, (1.0,), 0.01, 0.1)], True)

    monkeypatch.setattr(check.fea, "converge", solve)
    args = ("bracket", knee_setup_paper, [], "k" * 64, "z", 1.0)
    first = check.analyse_part(*args)
    path = tmp_path / "loadcheck" / f"{'k' * 64}-bracket.npz"
    assert (solves, first.from_cache) == ([1], False) and path.is_file()
    cached = check.analyse_part(*args)
    assert (solves, cached.from_cache) == ([1], True)
    assert np.array_equal(cached.unit.unit_stress_pa, unit.unit_stress_pa) and cached.levels == first.levels
    DAMAGE[damage](path)
    capsys.readouterr()
    again = check.analyse_part(*args)
    line = one_line(capsys.readouterr().err)
    assert line.startswith(f"warning: load-check cache {path} is damaged") and line.endswith("recomputing")
    assert (solves, again.from_cache) == ([1, 1], False)
    assert check.load_cached(path) is not None  # rewritten whole
    assert check.analyse_part(*args).from_cache and solves == [1, 1]


@pytest.mark.parametrize("stopped", ["elements", "time"])
def test_a_cached_check_stopped_short_is_solved_again_only_with_a_larger_limit(tmp_path, monkeypatch, stopped,
                                                                             knee_setup_paper):
    """Neither the time budget nor the element cap enters the cache key: an entry that stopped on one is
    reused under the same or a smaller limit, and solved again under a larger one (the hint "raise
    --time-budget / --max-elements" must work on a cached design)."""
    from kneedesign.loads import check, fea

    monkeypatch.setenv("KNEEDESIGN_CACHE", str(tmp_path))
    unit = _tiny_unit()
    solves = []

    def solve(*a, **k):
        solves.append((k["time_budget_s"], k["max_elements"]))
        return fea.Converged(None, unit, [fea.ConvergenceLevel(1, 30, (1.0,), 0.01, 0.1)], False, stopped)

    monkeypatch.setattr(check.fea, "converge", solve)

    def run(budget, cap):
        return check.analyse_part("bracket", knee_setup_paper, [], "k" * 64, "z", budget, max_elements=cap)

    first = run(10.0, 20_000)
    assert (first.stopped, first.from_cache, first.converged, len(solves)) == (stopped, False, False, 1)
    same = run(10.0, 20_000)
    assert (same.stopped, same.from_cache, len(solves)) == (stopped, True, 1)
    other = run(10.0, 40_000) if stopped == "time" else run(50.0, 20_000)  # the other limit raised: reused
    assert other.from_cache and len(solves) == 1
    larger = run(50.0, 20_000) if stopped == "time" else run(10.0, 40_000)
    assert not larger.from_cache and len(solves) == 2

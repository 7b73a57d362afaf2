"""Issue 12, part 3: every bad input exits 2 with one line, before anything is written; no silent garbage.

Each test is one repro of the issue. The CLI runs in this process (`main`), so a traceback of the old
code is an exception that fails the test, and a refusal is checked as exit 2 plus one stderr line
naming the option or file, with the folder's content unchanged.
"""

from __future__ import annotations

import errno
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from kneedesign.cli import main
from kneedesign.errors import InputFileError, ParameterError
from kneedesign.loads.logs import LoadLog, read_log, write_csv
from kneedesign.params import MJCF_TIMESTEP_S, PHYSICS_RATE_HZ, load_design

AS_ROOT = hasattr(os, "geteuid") and os.geteuid() == 0

#: the smallest study: the paper design standing on flat ground
STUDY = '[study]\nname = "tiny"\nduration_s = 0.5\nsample_hz = 50\n'


def tree(root: Path) -> dict[str, bytes | None]:
    """Every path under `root` with the bytes of files (None for folders)."""
    return {p.relative_to(root).as_posix(): (p.read_bytes() if p.is_file() else None)
            for p in sorted(root.rglob("*"))}


def refused(capsys, rc: int, *words: str) -> str:
    """Exit 2 and exactly one stderr line holding every word; returns the line."""
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2, err
    assert len(err) == 1, err
    for w in words:
        assert w in err[0], err
    return err[0]


def _log(n: int = 10, pos=None, loads: float = 1.0) -> LoadLog:
    rng = np.random.default_rng(0)
    q = np.tile([0.0, 0.4, -0.8], (n, 4, 1)) if pos is None else pos
    return LoadLog(np.arange(n) * 0.01, q, loads * rng.normal(0, 20, (n, 4, 3)),
                   loads * rng.normal(0, 100, (n, 4, 3)), loads * rng.normal(0, 100, (n, 4, 3)))


def _builds_in(cache: Path) -> list[str]:
    return sorted(p.name for p in (cache / "builds").glob("*")) if (cache / "builds").is_dir() else []


# ------------------------------------------------------------------------------ input files
def _unreadable(path: Path, monkeypatch) -> None:
    path.write_text("shin_tilt_deg = 8\n")
    if not AS_ROOT:
        path.chmod(0)
        return
    # root opens every file whatever its mode: let the kernel's refusal (EACCES) happen in software, at
    # the one call every way of reading a file goes through
    import builtins
    import io

    real = io.open

    def guarded_open(file, *args, **kwargs):
        if isinstance(file, (str, os.PathLike)) and Path(file) == path:
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(file))
        return real(file, *args, **kwargs)

    monkeypatch.setattr(io, "open", guarded_open)
    monkeypatch.setattr(builtins, "open", guarded_open)


# (a FIFO is refused too, but is left out here: the old code blocked on it forever)
CONFIGS = {
    "non-utf8": (lambda p, mp: p.write_bytes(b"shin_tilt_deg = 8\n# caf\xe9\n"), "not UTF-8 text (byte 0xe9"),
    "folder": (lambda p, mp: p.mkdir(), "is a folder"),
    "unreadable": (_unreadable, "Permission denied"),
}


@pytest.mark.parametrize("kind", CONFIGS)
def test_build_config_that_cannot_be_read_exits_2(tmp_path, monkeypatch, capsys, kind):
    make, words = CONFIGS[kind]
    cfg = tmp_path / "design.toml"
    make(cfg, monkeypatch)
    before = tree(tmp_path) if kind != "unreadable" else None
    monkeypatch.chdir(tmp_path)
    rc = main(["build", "--config", str(cfg), "--out", str(tmp_path / "o"), "--no-render", "--quiet"])
    refused(capsys, rc, str(cfg), words)
    assert not (tmp_path / "o").exists()
    if before is not None:
        assert tree(tmp_path) == before


def _random_bytes(p: Path) -> None:
    p.write_bytes(np.random.default_rng(1).bytes(4096))


def _pk_not_zip(p: Path) -> None:
    p.write_bytes(b"PK\x03\x04" + np.random.default_rng(2).bytes(500))


def _truncated_npz(p: Path) -> None:
    full = p.with_name("full.npz")
    np.savez(full, **_log().columns())
    p.write_bytes(full.read_bytes()[:300])
    full.unlink()


LOGS = {"random-bytes.csv": (_random_bytes, "not UTF-8 text"),
        "pk-not-zip.npz": (_pk_not_zip, "not a readable .npz file"),
        "truncated.npz": (_truncated_npz, "not a readable .npz file")}


@pytest.mark.parametrize("name", LOGS)
def test_loadcheck_log_that_is_no_log_exits_2(tmp_path, monkeypatch, capsys, name):
    make, words = LOGS[name]
    log = tmp_path / name
    make(log)
    before = tree(tmp_path)
    monkeypatch.chdir(tmp_path)
    rc = main(["loadcheck", "--loads", str(log), "--out", str(tmp_path / "o"), "--quiet"])
    refused(capsys, rc, str(log), words)
    assert tree(tmp_path) == before


# ------------------------------------------------------------------------------ output paths
BELOW_A_FILE = {
    "build": ["build", "--out", "afile/sub", "--no-render", "--quiet"],
    "sweep": ["sweep", "tiny.toml", "--out", "afile", "--quiet"],
    "sweep-below": ["sweep", "tiny.toml", "--out", "afile/run", "--quiet"],
    "rom": ["rom", "--plot", "afile/x.png"],
    "record": ["record", "--scenario", "stand", "--out", "afile/x.csv"],
    "export": ["export", "--target", "mjcf", "--out", "afile/x", "--quiet"],
}


@pytest.mark.parametrize("cmd", BELOW_A_FILE)
def test_out_path_below_a_file_exits_2_and_leaves_the_file(tmp_path, monkeypatch, capsys, cmd):
    (tmp_path / "afile").write_text("my notes\n")
    (tmp_path / "tiny.toml").write_text(STUDY)
    before = tree(tmp_path)
    monkeypatch.chdir(tmp_path)
    args = BELOW_A_FILE[cmd]
    flag = "--plot" if cmd == "rom" else "--out"
    refused(capsys, main(args), flag, "afile")
    assert tree(tmp_path) == before


def test_out_path_under_a_read_only_folder_exits_2(tmp_path, monkeypatch, capsys):
    ro = tmp_path / "ro"
    ro.mkdir()
    (ro / "keep.txt").write_text("mine\n")
    ro.chmod(0o555)
    if AS_ROOT:  # root may write in a 0555 folder; make the kernel's refusal (EACCES) happen in software
        real = os.mkdir

        def mkdir(path, *a, **k):
            if Path(path).parent == ro:
                raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(path))
            return real(path, *a, **k)

        monkeypatch.setattr(os, "mkdir", mkdir)
    before = tree(tmp_path)
    monkeypatch.chdir(tmp_path)
    try:
        rc = main(["build", "--out", str(ro / "sub"), "--no-render", "--quiet"])
        refused(capsys, rc, "--out", str(ro), "Permission denied")
        assert tree(tmp_path) == before
    finally:
        ro.chmod(0o755)


@pytest.mark.parametrize("out", [".", ".."])
def test_build_out_working_directory_exits_2(tmp_path, monkeypatch, capsys, out):
    work = tmp_path / "work"
    work.mkdir()
    (work / "notes.txt").write_text("mine\n")
    before = tree(tmp_path)
    monkeypatch.chdir(work)
    refused(capsys, main(["build", "--out", out, "--no-render", "--quiet"]), f"--out {out}", "working directory")
    assert tree(tmp_path) == before


def test_record_out_existing_folder_exits_2_before_building(tmp_path, monkeypatch, capsys):
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / "old.csv").write_text("time_s\n")
    before = tree(tmp_path)
    monkeypatch.chdir(tmp_path)
    refused(capsys, main(["record", "--scenario", "stand", "--out", "logs"]), "--out logs", "is a folder")
    assert tree(tmp_path) == before  # no build/ either


# ------------------------------------------------------------------------------ validate before writing
BEFORE_BUILDING = {
    "simulate-friction-0": (["simulate", "--friction", "0"], ["--friction", "(0, 10]"]),
    "simulate-mass-delta": (["simulate", "--mass-delta", "-60"], ["--mass-delta", "-60", "(-20, 100)"]),
    "simulate-sample-hz-0": (["simulate", "--sample-hz", "0"], ["--sample-hz", "(0, 500]"]),
    "simulate-sample-hz-above-physics": (["simulate", "--sample-hz", "1000"], ["--sample-hz", "1000", "(0, 500]"]),
    "simulate-duration-within-settle": (["simulate", "--duration", "0.2"], ["--duration", "0.2", "(0.3, 600]"]),
    "tilt-table-friction": (["tilt-table", "--friction", "-1"], ["--friction", "-1", "(0, 10]"]),
    "record-duration-0": (["record", "--scenario", "stand", "--duration", "0", "--out", "x.csv"],
                          ["--duration", "(0, 600]"]),
    "record-rate-above-physics": (["record", "--scenario", "stand", "--rate", "1000", "--out", "x.csv"],
                                  ["--rate", "1000", "(0, 500]"]),
}


@pytest.mark.parametrize("case", BEFORE_BUILDING)
def test_bad_option_is_refused_before_the_design_is_built(tmp_path, monkeypatch, capsys, case):
    args, words = BEFORE_BUILDING[case]
    cache = tmp_path / "cache"
    monkeypatch.setenv("KNEEDESIGN_CACHE", str(cache))
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    refused(capsys, main(args), *words)
    assert tree(work) == {}  # no build/paper-*/
    assert _builds_in(cache) == []


def test_physics_rate_constant_is_the_built_models_rate(paper_build):
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(paper_build.out_dir / "mjcf" / "scene.xml"))
    assert m.opt.timestep == MJCF_TIMESTEP_S and PHYSICS_RATE_HZ == 500.0


def test_engine_refuses_sampling_above_the_physics_rate(paper_build):
    from kneedesign.sim.engine import Case, run_cases

    scene = paper_build.out_dir / "mjcf" / "scene.xml"
    with pytest.raises(ParameterError, match=r"sample_hz=1000 is above the physics rate: valid \(0, 500\]"):
        run_cases(scene, [Case()], sample_hz=1000.0, duration_s=0.5)


def test_study_sample_rate_above_the_physics_rate_names_key_and_line(tmp_path):
    from kneedesign.studies.spec import parse_study

    text = STUDY.replace("sample_hz = 50", "sample_hz = 1000")
    with pytest.raises(InputFileError, match=r"s\.toml:4: \[study\] sample_hz: 1000 is out of range: valid \(0, 500\]"):
        parse_study(text, tmp_path / "s.toml")


@pytest.mark.parametrize("extra", [[], ["--preset", "stock"]], ids=["nan-log", "stock-design"])
def test_build_strict_with_a_bad_load_log_builds_nothing(tmp_path, monkeypatch, capsys, extra):
    cache = tmp_path / "cache"
    monkeypatch.setenv("KNEEDESIGN_CACHE", str(cache))
    log = tmp_path / "nan.csv"
    write_csv(_log(), log)
    if not extra:
        lines = log.read_text().splitlines()
        row = lines[3].split(",")
        row[5] = "nan"
        log.write_text("\n".join(lines[:3] + [",".join(row)] + lines[4:]) + "\n")
    monkeypatch.chdir(tmp_path)
    rc = main(["build", "--strict", "--loads", str(log), "--out", str(tmp_path / "o"), "--no-render", "--quiet", *extra])
    refused(capsys, rc, str(log), "non-numeric value 'nan'" if not extra else "knee=false")
    assert not (tmp_path / "o").exists()
    assert _builds_in(cache) == []


def test_sweep_with_an_unreachable_scheduler_writes_nothing(tmp_path, monkeypatch, capsys):
    (tmp_path / "tiny.toml").write_text(STUDY)
    before = tree(tmp_path)
    monkeypatch.chdir(tmp_path)
    rc = main(["sweep", "tiny.toml", "--out", "o", "--scheduler", "tcp://127.0.0.1:1", "--quiet"])
    refused(capsys, rc, "--scheduler tcp://127.0.0.1:1", "cannot connect")
    assert tree(tmp_path) == before  # no results.sqlite, study.toml or .sweep.lock


@pytest.mark.parametrize("flag,value,valid", [("--time-budget", "0", "> 0"), ("--time-budget", "-5", "> 0"),
                                              ("--time-budget", "nan", "> 0"), ("--max-elements", "0", ">= 10000"),
                                              ("--max-elements", "9999", ">= 10000")])
def test_loadcheck_refinement_limits_are_checked_before_the_check_starts(tmp_path, monkeypatch, capsys, flag, value,
                                                                        valid):
    import kneedesign.loads.check as check

    def reached(design):  # the old code went on to mesh and solve with this budget
        raise RuntimeError("the check started")

    monkeypatch.setattr(check, "knee_setup", reached)
    log = write_csv(_log(), tmp_path / "good.csv")
    before = tree(tmp_path)
    monkeypatch.chdir(tmp_path)
    rc = main(["loadcheck", "--loads", str(log), "--out", "o", flag, value, "--quiet"])
    refused(capsys, rc, flag, valid)
    assert tree(tmp_path) == before


@pytest.mark.parametrize("value", ["0", "nan"])
def test_build_strict_time_budget_must_be_positive_before_anything_is_built(tmp_path, monkeypatch, capsys, value):
    cache = tmp_path / "cache"
    monkeypatch.setenv("KNEEDESIGN_CACHE", str(cache))
    log = write_csv(_log(), tmp_path / "good.csv")
    monkeypatch.chdir(tmp_path)
    rc = main(["build", "--strict", "--loads", str(log), "--time-budget", value, "--out", str(tmp_path / "o"),
               "--no-render", "--quiet"])
    refused(capsys, rc, "--time-budget", "> 0")
    assert not (tmp_path / "o").exists()
    assert _builds_in(cache) == []


def test_build_strict_element_cap_is_checked_before_anything_is_built(tmp_path, monkeypatch, capsys):
    cache = tmp_path / "cache"
    monkeypatch.setenv("KNEEDESIGN_CACHE", str(cache))
    log = write_csv(_log(), tmp_path / "good.csv")
    monkeypatch.chdir(tmp_path)
    rc = main(["build", "--strict", "--loads", str(log), "--max-elements", "100", "--out", str(tmp_path / "o"),
               "--no-render", "--quiet"])
    refused(capsys, rc, "--max-elements=100", ">= 10000")
    assert not (tmp_path / "o").exists()
    assert _builds_in(cache) == []


# ------------------------------------------------------------------------------ silent garbage
def _with_column(column: str, values) -> np.ndarray:
    q = np.tile([0.0, 0.4, -0.8], (10, 4, 1))
    legs, joints = ("LF", "RF", "LH", "RH"), ("HAA", "HFE", "KFE")
    leg, joint = column.split("_")[:2]
    q[:, legs.index(leg), joints.index(joint)] = values
    return q


DEGREES = {  # column, values [as logged], writer
    "HFE-in-degrees-csv": ("LF_HFE_pos_rad", np.full(10, 40.0), "csv"),
    "KFE-in-degrees-csv": ("RH_KFE_pos_rad", np.linspace(-100.0, -80.0, 10), "csv"),
    "HAA-beyond-its-limit-csv": ("RF_HAA_pos_rad", np.full(10, 0.9), "csv"),
    "HFE-in-degrees-npz-columns": ("LH_HFE_pos_rad", np.full(10, -30.0), "npz-columns"),
    "KFE-in-degrees-npz-arrays": ("LF_KFE_pos_rad", np.full(10, 300.0), "npz-arrays"),
}


@pytest.mark.parametrize("case", DEGREES)
def test_rad_column_holding_degrees_is_refused_naming_the_column(tmp_path, case):
    column, values, kind = DEGREES[case]
    log = _log(pos=_with_column(column, values))
    if kind == "csv":
        path = write_csv(log, tmp_path / "deg.csv")
    elif kind == "npz-columns":
        path = tmp_path / "deg.npz"
        np.savez(path, **log.columns())
    else:
        path = tmp_path / "deg.npz"
        np.savez(path, time_s=log.time_s, pos_rad=log.pos_rad, tau_Nm=log.tau_Nm)
    name = column if kind != "npz-arrays" else column.rsplit("_", 2)[0]
    with pytest.raises(InputFileError, match=name) as e:
        read_log(path)
    assert "beyond the joint's range" in str(e.value) and "\n" not in str(e.value)


def test_angles_at_the_joint_limits_are_accepted(tmp_path):
    q = np.tile([0.0, 0.4, -0.8], (10, 4, 1))
    q[:, :, 0] = np.linspace(-0.72, 0.72, 10)[:, None]
    q[:, :, 1] = np.linspace(-2 * math.pi, 2 * math.pi, 10)[:, None]
    q[:, :, 2] = -math.pi
    back = read_log(write_csv(_log(pos=q), tmp_path / "limits.csv"))
    np.testing.assert_array_equal(back.pos_rad, q)


def test_csv_with_a_utf8_bom_is_read(tmp_path):
    log = _log()
    plain = write_csv(log, tmp_path / "plain.csv")
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + plain.read_bytes())
    a, b = read_log(plain), read_log(bom)
    for k in ("time_s", "pos_rad", "tau_Nm", "knee_force_N", "foot_force_N"):
        np.testing.assert_array_equal(getattr(b, k), getattr(a, k))


class _UnitStress:
    """Stand-in for a solved part (the FEA is not what this checks): 1 MPa per newton of load."""

    n_elements = 1
    nodes_m = tets = None  # the refinement for recorded cases starts from these (the stand-in ignores them)

    def coefficients(self, loads):
        return sum(float(np.linalg.norm(ld.force_N)) for ld in loads.values())

    def peak(self, c):
        from kneedesign.loads.fea import Peak

        return Peak(1e6 * c, np.zeros(3), 1e6 * c, 0)

    def peaks(self, cs):
        return [self.peak(c) for c in cs]


def test_log_without_load_is_reported_in_loadcheck_json(tmp_path, monkeypatch):
    import kneedesign.loads.check as check
    from kneedesign.loads.check import NO_LOAD, PartModel, check_design

    monkeypatch.setattr(check, "analyse_part", lambda name, *a, **k: PartModel(
        name, _UnitStress(), True, [], 46e6, None, "pa12_sls"))
    res = check_design(load_design(), None, tmp_path / "o", log=_log(loads=0.0), pictures=False)
    loaded = check_design(load_design(), None, tmp_path / "l", log=_log(), pictures=False).report
    assert "recorded" not in loaded and [c for c in loaded["cases"] if c["name"].startswith("recorded:")]
    written = json.loads((tmp_path / "o" / "loadcheck.json").read_text())
    assert written == res.report
    assert written["recorded"] == NO_LOAD == "no load in log"
    assert not [c for c in written["cases"] if c["name"].startswith("recorded:")]
    assert [c for c in written["cases"] if c["name"].startswith("corner:")]  # the corner cases still run


def test_the_bound_an_error_prints_is_accepted():
    # first print: wheel_lateral_offset_m must be >= flange thickness + half the wheel width = 0.006 + 0.02 (= 0.026000000000000002)
    with pytest.raises(ParameterError, match=r"valid \[0\.026, 0\.2\] m"):
        load_design("paper_first_print", overrides={"wheel_lateral_offset_m": "0.0259"})
    assert load_design("paper_first_print", overrides={"wheel_lateral_offset_m": "0.026"}).wheel_lateral_offset_m == 0.026
    # the same tolerance serves the plain ranges: a bound is accepted, a step beyond it is not
    assert load_design("paper_first_print", overrides={"wheel_width_m": "0.1", "wheel_lateral_offset_m": "0.056"}).wheel_width_m == 0.1
    with pytest.raises(ParameterError, match="wheel_width_m"):
        load_design("paper_first_print", overrides={"wheel_width_m": "0.1000001"})


def test_negative_zero_hashes_as_zero():
    from kneedesign.params import Design

    zero = load_design("paper", overrides={"wheel_radial_offset_m": "0"})
    neg = load_design("paper", overrides={"wheel_radial_offset_m": "-0"})
    assert math.copysign(1.0, neg.wheel_radial_offset_m) == 1.0
    assert neg.hash == zero.hash == load_design("paper").hash
    assert Design(shin_tilt_deg=7).hash == Design(shin_tilt_deg=7.0).hash  # an int for a float field, too
    assert isinstance(Design(shin_tilt_deg=7).shin_tilt_deg, float)


def test_simulate_json_is_valid_json(paper_build, capsys, monkeypatch):
    # a case with no scored sample has every margin undefined (it printed NaN); such a run is now refused
    # up front for a short --duration, so an engine result without samples stands in for it here
    import kneedesign.sim.engine as engine

    def unscored(model, cases, **kw):
        return [engine.CaseResult(case=c, status="error", reason="no sample after settle") for c in cases]

    monkeypatch.setattr(engine, "run_cases", unscored)
    rc = main(["simulate", "--build-dir", str(paper_build.out_dir), "--posture", "stand", "--duration", "1", "--json"])
    out = capsys.readouterr().out

    def no_constant(name):
        raise AssertionError(f"{name} is not JSON")

    metrics = json.loads(out, parse_constant=no_constant)
    assert rc == 1 and metrics["status"] == "error"
    assert metrics["giim_min_rad"] is None and metrics["cog_height_m"] is None


def test_empty_cache_variable_is_treated_as_unset(monkeypatch):
    from kneedesign.paths import cache_dir

    monkeypatch.setenv("KNEEDESIGN_CACHE", "")
    assert cache_dir() == Path.home() / ".cache" / "kneedesign"
    monkeypatch.delenv("KNEEDESIGN_CACHE")
    assert cache_dir() == Path.home() / ".cache" / "kneedesign"


def test_working_directory_is_refused_only_as_a_folder_replaced_whole(tmp_path, monkeypatch):
    from kneedesign.fsutil import check_out_path

    monkeypatch.chdir(tmp_path)
    assert check_out_path(Path("."), "--out") == Path(".")  # sweep, loadcheck, simulate add files to it
    with pytest.raises(ParameterError, match="working directory"):
        check_out_path(Path("."), "--out", replaced=True)  # build, export replace it as a whole
    assert list(tmp_path.iterdir()) == []  # the writability probe leaves nothing

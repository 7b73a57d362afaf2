"""Load logs (CSV, NPZ, ROS 1 and ROS 2 bags), statics, `kneedesign record` round trip, bad input and linearity."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from kneedesign.errors import InputFileError, ParameterError
from kneedesign.loads.logs import JOINT_NAMES, LoadLog, read_csv, read_log, write_csv
from kneedesign.loads.statics import contact_force_from_torque, part_loads, torque_from_contact_force
from kneedesign.params import load_design

ROOT = Path(__file__).resolve().parents[1]


def _random_log(n=40, seed=0, forces=True) -> LoadLog:
    rng = np.random.default_rng(seed)
    return LoadLog(np.arange(n) * 0.01 + 1.0, rng.uniform(-0.7, 0.7, (n, 4, 3)),  # inside every joint range
                   rng.normal(0, 20, (n, 4, 3)),
                   rng.normal(0, 100, (n, 4, 3)) if forces else None, rng.normal(0, 100, (n, 4, 3)) if forces else None)


@pytest.fixture(scope="module")
def setup():
    from kneedesign.loads.check import knee_setup

    return knee_setup(load_design())


# ------------------------------------------------------------------------------------------ logs
def test_csv_round_trip_is_exact(tmp_path):
    log = _random_log()
    back = read_csv(write_csv(log, tmp_path / "a.csv"))
    for k in ("time_s", "pos_rad", "tau_Nm", "knee_force_N", "foot_force_N"):
        np.testing.assert_array_equal(getattr(back, k), getattr(log, k))
    assert not list(tmp_path.glob(".*tmp"))  # the atomic writer leaves no temporary file


def test_npz_with_column_keys_or_arrays(tmp_path):
    log = _random_log()
    np.savez(tmp_path / "cols.npz", **log.columns())
    np.savez(tmp_path / "arr.npz", time_s=log.time_s, pos_rad=log.pos_rad, tau_Nm=log.tau_Nm)
    a, b = read_log(tmp_path / "cols.npz"), read_log(tmp_path / "arr.npz")
    np.testing.assert_array_equal(a.foot_force_N, log.foot_force_N)
    np.testing.assert_array_equal(b.tau_Nm, log.tau_Nm)
    assert b.knee_force_N is None
    assert a.tau_dict()["RH_KFE"][3] == log.tau_Nm[3, 3, 2]


def _bag_messages(ts, times_s, pos, eff):
    """(receive time [ns], JointState, Header) per sample, in the typestore `ts` (ROS 1 or ROS 2 types).

    The JointState lists our joints in reverse order plus an unrelated joint (which the reader must ignore).
    """
    JointState = ts.types["sensor_msgs/msg/JointState"]
    Header = ts.types["std_msgs/msg/Header"]
    Time = ts.types["builtin_interfaces/msg/Time"]
    ros1 = "seq" in Header.__dataclass_fields__
    names = list(JOINT_NAMES)[::-1] + ["unrelated_joint"]
    for k, (t, p, e) in enumerate(zip(times_s, pos, eff)):
        sec = int(np.floor(t))
        head = {"seq": k} if ros1 else {}
        msg = JointState(header=Header(**head, stamp=Time(sec=sec, nanosec=int(round((t - sec) * 1e9))), frame_id=""),
                         name=names, position=np.append(p[::-1], 9.0), velocity=np.zeros(13),
                         effort=np.append(e[::-1], -9.0))
        yield int(t * 1e9), msg, Header(**head, stamp=Time(sec=sec, nanosec=0), frame_id="x")


def _write_ros2_bag(path: Path, storage, times_s, pos, eff, topic="/joint_states"):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    with Writer(path, version=9, storage_plugin=plugin) as w:
        conn = w.add_connection(topic, "sensor_msgs/msg/JointState", typestore=ts)
        other = w.add_connection("/imu_like", "std_msgs/msg/Header", typestore=ts)
        for t_ns, msg, head in _bag_messages(ts, times_s, pos, eff):
            w.write(conn, t_ns, ts.serialize_cdr(msg, conn.msgtype))
            w.write(other, t_ns, ts.serialize_cdr(head, other.msgtype))


def _write_ros1_bag(path: Path, times_s, pos, eff, topic="/joint_states"):
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    with Writer(path) as w:
        conn = w.add_connection(topic, "sensor_msgs/msg/JointState", typestore=ts)
        other = w.add_connection("/imu_like", "std_msgs/msg/Header", typestore=ts)
        for t_ns, msg, head in _bag_messages(ts, times_s, pos, eff):
            w.write(conn, t_ns, ts.serialize_ros1(msg, conn.msgtype))
            w.write(other, t_ns, ts.serialize_ros1(head, other.msgtype))


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_ros2_bag_is_read(tmp_path, storage):
    rng = np.random.default_rng(1)
    t = 100.0 + 0.02 * np.arange(6)
    pos, eff = rng.uniform(-0.7, 0.7, (6, 12)), rng.normal(0, 30, (6, 12))
    bag = tmp_path / "bag"
    _write_ros2_bag(bag, storage, t, pos, eff)
    for path in (bag, next(bag.glob("*.db3" if storage == "sqlite3" else "*.mcap"))):
        log = read_log(path)
        np.testing.assert_allclose(log.time_s, t - t[0], atol=1e-9)
        np.testing.assert_array_equal(log.pos_rad.reshape(6, 12), pos)
        np.testing.assert_array_equal(log.tau_Nm.reshape(6, 12), eff)
    with pytest.raises(InputFileError, match=r"no topic '/js'; the bag has: /imu_like .*, /joint_states"):
        read_log(bag, topic="/js")


def test_ros1_bag_is_read(tmp_path):
    rng = np.random.default_rng(2)
    t = 1.7e9 + 0.0025 * np.arange(5)  # epoch stamps, 400 Hz
    pos, eff = rng.uniform(-0.7, 0.7, (5, 12)), rng.normal(0, 30, (5, 12))
    bag = tmp_path / "walk.bag"
    _write_ros1_bag(bag, t, pos, eff)
    log = read_log(bag)
    np.testing.assert_allclose(log.time_s, t - t[0], atol=1e-6)
    np.testing.assert_array_equal(log.pos_rad.reshape(5, 12), pos)
    np.testing.assert_array_equal(log.tau_Nm.reshape(5, 12), eff)
    assert log.knee_force_N is None and log.foot_force_N is None
    with pytest.raises(InputFileError, match=r"no topic '/js'; the bag has: /imu_like .*, /joint_states"):
        read_log(bag, topic="/js")


# ------------------------------------------------------------------------------------------ statics
def test_foot_force_recovered_from_the_torques_it_generates(setup):
    rng = np.random.default_rng(2)
    for leg, kin in setup.kinematics.items():
        q = np.column_stack([rng.uniform(-0.4, 0.4, 50), rng.uniform(-1.2, 1.2, 50), rng.uniform(0.6, 2.2, 50)])
        if leg in ("LH", "RH"):
            q[:, 1:] *= -1
        F = rng.normal(0, 200, (50, 3)) + [0, 0, 300]
        p = kin.foot_center_m - [0, 0, kin.foot_radius_m]
        tau = torque_from_contact_force(kin, q, F, p)
        F2, ok = contact_force_from_torque(kin, q, tau, p)
        assert ok.all()
        np.testing.assert_allclose(F2, F, atol=1e-8 * np.abs(F).max())


def test_jacobian_matches_finite_differences(setup):
    kin = setup.kinematics["RF"]
    q = np.array([[0.1, 0.5, -1.0]])
    p = kin.foot_center_m

    def pos(qq):
        R, o, _, _ = kin.chain(qq)
        return o + R[0] @ p

    J = kin.jacobian(q, p)[0]
    fd = np.column_stack([(pos(q + 1e-6 * e) - pos(q - 1e-6 * e))[0] / 2e-6 for e in np.eye(3)])
    np.testing.assert_allclose(J, fd, atol=1e-8)


def test_part_loads_from_torques_and_mirroring(setup):
    # a level robot standing: a vertical ground force on each foot, torques from statics
    n = 5
    q = np.tile(np.array([0.0, 0.4, -0.8, 0.0, 0.4, -0.8, 0.0, -0.4, 0.8, 0.0, -0.4, 0.8]), (n, 1)).reshape(n, 4, 3)
    F = np.array([[10.0, 20.0, 150.0]])
    tau = np.zeros((n, 4, 3))
    for i, leg in enumerate(("LF", "RF", "LH", "RH")):
        kin = setup.kinematics[leg]
        R, _, _, _ = kin.chain(q[:, i])
        down = np.einsum("tji,j->ti", R, [0, 0, -1.0])
        p = kin.foot_center_m - kin.foot_radius_m * down
        tau[:, i] = torque_from_contact_force(kin, q[:, i], np.repeat(F, n, 0), p)
    pl = part_loads(LoadLog(np.arange(n) * 0.1, q, tau), setup.kinematics)
    for i, leg in enumerate(("LF", "RF", "LH", "RH")):
        kin = setup.kinematics[leg]
        R, _, _, _ = kin.chain(q[:, i])
        expect = kin.to_part(np.einsum("tji,tj->ti", R, np.repeat(F, n, 0)))
        np.testing.assert_allclose(pl.foot_force_N[:, i], expect, atol=1e-6)
    # right legs are mirrored into the left part frame: the lateral component flips sign
    assert pl.foot_force_N[0, 0, 1] == pytest.approx(-pl.foot_force_N[0, 1, 1], abs=1e-6)


# ------------------------------------------------------------------------------------------ record
@pytest.fixture(scope="module")
def built(tmp_path_factory):
    from kneedesign.build import build_design

    return build_design(load_design(), tmp_path_factory.mktemp("build") / "out", progress=False,
                        render=False).out_dir


def test_recorded_log_round_trips_through_the_csv_reader(built, tmp_path):
    from kneedesign.loads.record import record_scenario

    log = record_scenario(built / "mjcf" / "scene.xml", "crawl", duration_s=0.3, rate_hz=100)
    back = read_csv(write_csv(log, tmp_path / "crawl.csv"))
    for k in ("time_s", "pos_rad", "tau_Nm", "knee_force_N", "foot_force_N", "base_quat_wxyz"):
        np.testing.assert_array_equal(getattr(back, k), getattr(log, k))
    # physics sanity: resting on knees and feet, the ground carries the robot's weight
    total_z = back.knee_force_N[-1, :, 2].sum() + back.foot_force_N[-1, :, 2].sum()
    from kneedesign.loads.check import knee_setup

    assert total_z == pytest.approx(knee_setup(load_design()).mass_kg * 9.81, rel=0.1)
    assert back.knee_force_N[-1, :, 2].min() > 0  # crawl: every knee wheel is on the ground


def test_record_cli_writes_the_csv(built, tmp_path):
    out = tmp_path / "stand.csv"
    r = subprocess.run([sys.executable, "-m", "kneedesign.cli", "record", "--scenario", "stand", "--duration", "0.1",
                        "--build-dir", str(built), "--out", str(out)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    log = read_csv(out)
    assert log.n_samples >= 20 and log.foot_force_N is not None


# ------------------------------------------------------------------------------------------ bad input
def _csv_lines(tmp_path):
    p = write_csv(_random_log(10, forces=False), tmp_path / "good.csv")
    return p.read_text().splitlines()


def _bad_cases(tmp_path):
    lines = _csv_lines(tmp_path)
    header = lines[0].split(",")
    col = header.index("LF_HFE_tau_Nm")
    missing = [",".join(h if h != "RH_KFE_tau_Nm" else "RH_KFE_torque" for h in header)] + lines[1:]
    row = lines[4].split(",")
    row[col] = "abc"
    nonnum = lines[:4] + [",".join(row)] + lines[5:]
    back = lines[1].split(",")
    nonmono = lines[:6] + [",".join([back[0]] + lines[6].split(",")[1:])] + lines[7:]
    cases = {"missing.csv": (missing, "missing column 'RH_KFE_tau_Nm'"),
             "nonnum.csv": (nonnum, rf"line 5, column {col + 1} \('LF_HFE_tau_Nm'\): non-numeric value 'abc'"),
             "nonmono.csv": (nonmono, r"line 7: time_s .* is not after the previous sample")}
    out = {}
    for name, (text, msg) in cases.items():
        (tmp_path / name).write_text("\n".join(text) + "\n")
        out[tmp_path / name] = msg
    bag = tmp_path / "bag"
    _write_ros2_bag(bag, "sqlite3", [1.0, 1.1], np.zeros((2, 12)), np.zeros((2, 12)), topic="/other_states")
    out[bag] = "no topic '/joint_states'; the bag has: /imu_like .*, /other_states"
    return out


def test_bad_input_raises_one_line_errors(tmp_path):
    for path, msg in _bad_cases(tmp_path).items():
        with pytest.raises(InputFileError, match=msg) as e:
            read_log(path)
        assert "\n" not in str(e.value)


def test_bad_input_through_the_cli_exits_2_and_writes_nothing(tmp_path):
    for path, msg in _bad_cases(tmp_path).items():
        out = tmp_path / f"out-{path.stem}"
        r = subprocess.run([sys.executable, "-m", "kneedesign.cli", "loadcheck", "--loads", str(path), "--out",
                            str(out), "--quiet"], capture_output=True, text=True, cwd=ROOT)
        assert r.returncode == 2, (path, r.stdout, r.stderr)
        assert "Traceback" not in r.stderr
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and __import__("re").search(msg, lines[0]), lines
        assert not out.exists()


def test_bad_required_sf_is_a_parameter_error(tmp_path):
    from kneedesign.loads.check import check_design

    with pytest.raises(ParameterError, match="required_sf"):
        check_design(load_design(), tmp_path / "x.csv", tmp_path, required_sf=0.0)


def test_corner_case_file_errors(tmp_path):
    from kneedesign.loads.check import load_corner_cases

    p = tmp_path / "c.toml"
    p.write_text('[[case]]\nname = "x"\ncontact = "elbow"\n')
    with pytest.raises(InputFileError, match="contact='elbow'"):
        load_corner_cases(p)
    assert [c.name for c in load_corner_cases()] == [
        "full_weight_one_knee", "drop_on_knees", "slope30_lateral_in", "slope30_lateral_out",
        "kfe_peak_torque_foot_blocked"]


# ------------------------------------------------------------------------------------------ linearity
def test_doubling_every_recorded_load_halves_every_safety_factor(tmp_path, monkeypatch, setup):
    from kneedesign.loads.check import MAX_ELEMENTS, check_design

    monkeypatch.setenv("KNEEDESIGN_CACHE", str(tmp_path / "cache"))
    rng = np.random.default_rng(3)
    n = 30
    q = np.tile(np.array([0.0, 0.4, -0.8, 0.0, 0.4, -0.8, 0.0, -0.4, 0.8, 0.0, -0.4, 0.8]), (n, 1)).reshape(n, 4, 3)
    log = LoadLog(np.arange(n) * 0.01, q, rng.normal(0, 20, (n, 4, 3)), rng.normal(0, 150, (n, 4, 3)),
                  rng.normal(0, 150, (n, 4, 3)))
    kw = dict(pictures=False, time_budget_s=1.0)  # level-0 mesh only: linearity does not need convergence
    one = check_design(load_design(), None, tmp_path / "one", log=log, **kw).report
    two = check_design(load_design(), None, tmp_path / "two", log=log.scaled(2.0), **kw).report
    assert (tmp_path / "one" / "loadcheck.json").is_file()
    assert json.loads((tmp_path / "one" / "loadcheck.json").read_text()) == one
    rec1 = {c["name"]: c for c in one["cases"] if c["name"].startswith("recorded:")}
    rec2 = {c["name"]: c for c in two["cases"] if c["name"].startswith("recorded:")}
    assert rec1 and rec1.keys() == rec2.keys()
    for name, c in rec1.items():
        assert rec2[name]["safety_factor"] == pytest.approx(c["safety_factor"] / 2, rel=1e-9)
        assert rec2[name]["max_von_mises_pa"] == pytest.approx(2 * c["max_von_mises_pa"], rel=1e-9)
        if c["fatigue_safety_factor"] is not None:
            assert rec2[name]["fatigue_safety_factor"] == pytest.approx(c["fatigue_safety_factor"] / 2, rel=1e-9)
    corner1 = [c for c in one["cases"] if c["name"].startswith("corner:")]
    corner2 = [c for c in two["cases"] if c["name"].startswith("corner:")]
    assert corner1 == corner2  # corner cases do not depend on the log
    zero = check_design(load_design(), None, tmp_path / "zero", log=log.scaled(0.0), **kw).report
    assert not [c for c in zero["cases"] if c["name"].startswith("recorded:")]  # no load, no recorded case
    assert set(one) == {"cases", "min_safety_factor", "required_safety_factor", "pass", "mesh"}
    assert set(one["mesh"]) == {"elements", "converged", "recorded_unconverged", "refined_for_recorded", "stopped",
                                "max_elements", "peak_growing", "submodel_buffer_m", "at_sharp_edge_zone"}
    assert one["mesh"]["peak_growing"] == {"bracket": False, "shin": False}  # (one level: nothing to judge)
    # the recorded cases that decide (below twice the required factor) are named: the mesh is not refined for them
    deciding = {c["name"] for c in one["cases"] if c["name"].startswith("recorded:")
                and min(c["safety_factor"], c["fatigue_safety_factor"] or float("inf")) < 2.0 * one["required_safety_factor"]}
    assert deciding and set(one["mesh"]["recorded_unconverged"]) == deciding
    # ... and why: the 1 s budget (the corner cases' pass, then the recorded pass that could not start)
    assert one["mesh"]["stopped"]["bracket"] == "time" and one["mesh"]["max_elements"] == MAX_ELEMENTS
    assert zero["mesh"]["recorded_unconverged"] == []
    for c in one["cases"]:
        assert set(c) == {"name", "max_von_mises_pa", "safety_factor", "fatigue_safety_factor", "pass", "location_m",
                          "at_sharp_edge_zone"}


def test_shin_cache_is_keyed_on_the_shin_alone(setup):
    """A bracket-only change (and a change of the robot's mass) keeps the shin's cache entry; a change of
    the tube does not. The bracket's entry follows the whole design and the FEA settings."""
    from kneedesign.loads.check import FeaSettings, cache_key, knee_setup

    d = load_design()
    other = d.with_(bracket_flange_thickness_m=0.008, bracket_bolt_count=8, foot_mass_kg=0.4)
    tube = d.with_(shin_outer_diameter_m=0.028)
    key = lambda design, part, s=FeaSettings(): cache_key(design, part, "x", s, knee_setup(design))  # noqa: E731
    assert key(other, "shin") == key(d, "shin")
    assert key(tube, "shin") != key(d, "shin")
    assert key(other, "bracket") != key(d, "bracket")
    assert key(d, "bracket", FeaSettings(supports="bores")) != key(d, "bracket")
    assert key(d, "shin", FeaSettings(supports="bores")) == key(d, "shin")  # the shin has no bolts
    assert key(d, "bracket", FeaSettings(whole_levels=True)) != key(d, "bracket")  # (its levels are solved otherwise)


def test_loadcheck_cli_rejects_unknown_supports(tmp_path):
    r = subprocess.run([sys.executable, "-m", "kneedesign.cli", "loadcheck", "--loads", "x.csv", "--supports", "glue",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "invalid choice: 'glue'" in r.stderr and not (tmp_path / "o").exists()


def test_washer_supports_leave_out_one_washer_radius_and_bores_the_usual_zone(setup):
    """The washer model's singular zone is the washer's outer radius (ISO 7089: 2.1 x the hole's radius);
    the clamped bores keep the model's 2 mm."""
    from kneedesign.loads import check

    r_washer = check.WASHER_DIAMETER_RATIO * setup.design.bracket_bolt_diameter_m / 2
    (washers,), _ = check.bracket_regions(setup, "washer")
    assert washers.radius_m == washers.exclusion_m == pytest.approx(r_washer)
    (bores,), _ = check.bracket_regions(setup, "bores")
    assert bores.exclusion_m is None


def test_shin_is_refined_for_the_design_when_it_comes_near_the_required_factor(tmp_path, monkeypatch):
    """At a required factor of 5 the shin (SF about 7.7) is within twice of it: it is re-solved for the
    design's own cases, with those loads taken into the piece's frame. On the same level-0 mesh (a tight time
    budget stops refinement) that must give the same stresses as the unit loads placed into the part frame."""
    from kneedesign.loads.check import check_design

    monkeypatch.setenv("KNEEDESIGN_CACHE", str(tmp_path / "cache"))
    log = _random_log(20, seed=4)
    kw = dict(pictures=False, time_budget_s=0.5, log=log)
    relaxed = check_design(load_design(), None, tmp_path / "a", required_sf=1.0, **kw)
    strict = check_design(load_design(), None, tmp_path / "b", required_sf=5.0, **kw)
    assert list(tmp_path.joinpath("cache", "loadcheck").glob("*-shin-refined.npz"))
    shin = lambda r: {c["name"]: c for c in r.report["cases"] if c["name"].endswith("/shin")}  # noqa: E731
    a, b = shin(relaxed), shin(strict)
    assert a and a.keys() == b.keys()
    for name in a:
        assert b[name]["max_von_mises_pa"] == pytest.approx(a[name]["max_von_mises_pa"], rel=1e-5)
        np.testing.assert_allclose(b[name]["location_m"], a[name]["location_m"], atol=1e-9)


def test_recorded_cases_below_twice_the_required_factor_are_refined_for(tmp_path, monkeypatch):
    """A log whose recorded cases pass twice the required factor on the corner cases' mesh reuses it (no new solve);
    one with a recorded case below that line refines the bracket on from that mesh, watching every recorded case
    (as its fatigue equivalent) with the corner cases, under a key that follows the log. The refinement itself is
    stood in for here (it is `fea.converge`, tested in test_fea.py); its verdict decides `recorded_unconverged`."""
    from dataclasses import replace

    from kneedesign.loads import check

    monkeypatch.setenv("KNEEDESIGN_CACHE", str(tmp_path / "cache"))
    real, corner, calls, verdict = check.analyse_part, {}, [], {"converged": True}

    def spy(name, setup, conv, key, orientation, budget, progress=None, use_cache=True, settings=check.FeaSettings(),
            start=None, max_elements=check.MAX_ELEMENTS, alias_key=None, max_levels=check.MAX_LEVELS):
        if start is None:  # the corner cases' pass, on the level-0 mesh (a tight budget)
            m = real(name, setup, conv, key, orientation, 0.5, progress, use_cache, settings)
            corner[name] = (m, conv, key)
            return m
        calls.append({"name": name, "conv": conv, "key": key, "start": start, "budget": budget,
                      "cap": max_elements})
        return replace(corner[name][0], converged=verdict["converged"])

    monkeypatch.setattr(check, "analyse_part", spy)
    log = _random_log(20, seed=5)
    kw = dict(pictures=False, time_budget_s=1e4)
    for sf in (2.0, 5.0):  # the corner cases' meshes (a log without loads has no recorded case)
        check.check_design(load_design(), None, tmp_path / "z", log=log.scaled(0.0), required_sf=sf, **kw)
    quiet = check.check_design(load_design(), None, tmp_path / "q", log=log.scaled(0.02), **kw).report
    assert not calls and quiet["mesh"]["refined_for_recorded"] == [] == quiet["mesh"]["recorded_unconverged"]
    assert min(min(c["safety_factor"], c["fatigue_safety_factor"] or float("inf")) for c in quiet["cases"]
               if c["name"].startswith("recorded:")) >= 4.0

    loud = check.check_design(load_design(), None, tmp_path / "l", log=log, required_sf=5.0, **kw).report
    deciding = [c["name"] for c in loud["cases"] if c["name"].startswith("recorded:") and not c["name"].endswith("/shin")
                and min(c["safety_factor"], c["fatigue_safety_factor"]) < 10.0]
    bracket_unconverged = lambda r: [n for n in r["mesh"]["recorded_unconverged"] if not n.endswith("/shin")]  # noqa: E731
    assert deciding and loud["mesh"]["refined_for_recorded"] == deciding and bracket_unconverged(loud) == []
    (call,) = calls
    model, corner_conv, corner_key = corner["bracket"]
    assert call["start"] is model.unit  # on from the corner mesh, its unit stresses not solved again
    assert call["key"] != corner_key and call["conv"][:len(corner_conv)] == corner_conv
    extra = call["conv"][len(corner_conv):]
    recorded = [c for c in loud["cases"] if c["name"].startswith("recorded:") and not c["name"].endswith("/shin")]
    assert len(extra) == len(recorded)  # every recorded bracket case is watched, not only the deciding ones
    # each watched load is its case's fatigue equivalent: its static factor on the mesh is the case's fatigue factor
    peaks = model.unit.peaks(np.array([model.unit.coefficients(c) for c in extra]))
    for c, p in zip(recorded, peaks):
        assert model.strength_pa / p.von_mises_pa == pytest.approx(c["fatigue_safety_factor"], rel=1e-9)

    verdict["converged"] = False  # the refinement stopped on its budget: the deciding cases are named
    again = check.check_design(load_design(), None, tmp_path / "a", log=log.scaled(1.5), required_sf=5.0, **kw).report
    assert len(calls) == 2 and calls[1]["key"] != call["key"]  # another log, another entry
    assert bracket_unconverged(again) == again["mesh"]["refined_for_recorded"] != []
    assert calls[1]["cap"] == check.MAX_ELEMENTS

    # a corner cases' mesh already at the element cap is not refined for them: they are named, and why
    capped = check.check_design(load_design(), None, tmp_path / "c", log=log, required_sf=5.0, max_elements=10_000,
                                **kw).report
    assert len(calls) == 2 and capped["mesh"]["elements"] > 10_000
    assert bracket_unconverged(capped) == deciding and capped["mesh"]["refined_for_recorded"] == []
    assert capped["mesh"]["stopped"]["bracket"] == "elements" and capped["mesh"]["max_elements"] == 10_000
    assert capped["mesh"]["converged"] is False  # (the optimiser reads it as the check's verdict on convergence)
    assert "element cap (raise --max-elements)" in check.unconverged_note(capped["mesh"]["recorded_unconverged"],
                                                                          capped["mesh"]["stopped"])


def test_a_cold_check_refines_for_corner_and_recorded_cases_in_one_pass(tmp_path, monkeypatch):
    """Without the corner cases' mesh in the cache, the bracket is refined once, for the corner cases and every
    recorded case (as its fatigue equivalent) together, within both passes' budgets; converged, that entry is the
    corner cases' entry too (one file), so a check of another log starts from it. At a required factor of 0.5
    no case governs: the level-0 mesh is converged (its verdict stands on that mesh), so this runs in seconds."""
    import os

    from kneedesign.loads import check

    monkeypatch.setenv("KNEEDESIGN_CACHE", str(tmp_path / "cache"))
    real, calls = check.analyse_part, []

    def spy(name, setup, conv, key, orientation, budget, *args, **kwargs):
        calls.append({"name": name, "conv": conv, "key": key, "budget": budget, "start": kwargs.get("start"),
                      "alias": kwargs.get("alias_key"), "levels": kwargs.get("max_levels")})
        return real(name, setup, conv, key, orientation, budget, *args, **kwargs)

    monkeypatch.setattr(check, "analyse_part", spy)
    log = _random_log(20, seed=5)
    kw = dict(pictures=False, time_budget_s=30.0, required_sf=0.5)
    first = check.check_design(load_design(), None, tmp_path / "a", log=log, **kw).report
    (call,) = [c for c in calls if c["name"] == "bracket"]
    setup = check.knee_setup(load_design())
    corners = [v.bracket for c in check.load_corner_cases() for v in check.corner_variants(c, setup) if v.bracket]
    recorded = [c for c in first["cases"] if c["name"].startswith("recorded:") and not c["name"].endswith("/shin")]
    assert recorded and call["start"] is None and call["budget"] == 60.0 and call["levels"] == 2 * check.MAX_LEVELS
    assert call["conv"][:len(corners)] == corners and len(call["conv"]) == len(corners) + len(recorded)
    entry, alias = check.cache_path(call["key"], "bracket"), check.cache_path(call["alias"], "bracket")
    assert call["key"] != call["alias"] and os.path.samefile(entry, alias)
    assert first["mesh"]["converged"] is True and first["mesh"]["refined_for_recorded"] == []
    calls.clear()
    second = check.check_design(load_design(), None, tmp_path / "b", log=log.scaled(0.5), **kw).report
    (call2,) = [c for c in calls if c["name"] == "bracket"]  # the corner cases' entry, nothing to refine
    assert call2["key"] == call["alias"] and call2["alias"] is None and len(call2["conv"]) == len(corners)
    corner_cases = lambda r: [c for c in r["cases"] if c["name"].startswith("corner:")]  # noqa: E731
    assert corner_cases(second) == corner_cases(first)


def test_recorded_cases_the_cached_levels_settle_are_not_refined_again(tmp_path, monkeypatch):
    """On a converged corner-case mesh from the cache, the deciding recorded cases (as fatigue equivalents) are
    judged by `fea.settled_on` on that mesh and the coarser levels kept beside it: settled, the check is done,
    converged, without a solve; not settled, the bracket is refined for them as before. (`settled_on` itself is
    tested in test_fea.py on two cantilevers; here the cached levels are the level-0 mesh written as converged.)"""
    from kneedesign.loads import check, fea

    monkeypatch.setenv("KNEEDESIGN_CACHE", str(tmp_path / "cache"))
    log = _random_log(20, seed=5)
    kw = dict(pictures=False, time_budget_s=1e4, required_sf=5.0)
    check.check_design(load_design(), None, tmp_path / "z", log=log.scaled(0.0), time_budget_s=0.5, pictures=False,
                       required_sf=5.0)  # the corner cases' level-0 mesh, then written as converged, two levels kept
    setup = check.knee_setup(load_design())
    key = check.cache_key(load_design(), "bracket", check.corner_cases_path().read_text(),
                          check.FeaSettings(required_sf=5.0), setup)
    path = check.cache_path(key, "bracket")
    unit, _ = fea.UnitStresses.load(path)
    unit.save(path, [unit, unit], converged=True, levels="[]", stopped="converged", time_budget_s="1e4",
              max_elements=check.MAX_ELEMENTS)
    real, refined, judged = check.analyse_part, [], []

    def spy(*args, **kwargs):
        if kwargs.get("start") is not None or len(args) > 9:
            refined.append(args[3])
            raise AssertionError("refined")
        return real(*args, **kwargs)

    def verdict(answer):
        def settled(levels, cases, tol=fea.CONVERGENCE_TOL):
            judged.append((len(levels), len(cases)))
            assert [u.n_elements for u in levels] == [unit.n_elements] * 3
            return np.full(len(cases), answer)
        return settled

    monkeypatch.setattr(check, "analyse_part", spy)
    monkeypatch.setattr(check.fea, "settled_on", verdict(True))
    r = check.check_design(load_design(), None, tmp_path / "a", log=log, **kw).report
    deciding = [c["name"] for c in r["cases"] if c["name"].startswith("recorded:") and not c["name"].endswith("/shin")
                and min(c["safety_factor"], c["fatigue_safety_factor"]) < 10.0]
    assert deciding and judged == [(3, len(deciding))] and not refined
    assert r["mesh"]["refined_for_recorded"] == [] and not [n for n in r["mesh"]["recorded_unconverged"]
                                                            if not n.endswith("/shin")]
    monkeypatch.setattr(check.fea, "settled_on", verdict(False))
    with pytest.raises(AssertionError, match="refined"):
        check.check_design(load_design(), None, tmp_path / "b", log=log, **kw)
    assert len(refined) == 1 and len(judged) == 2


def test_a_budget_too_small_to_refine_for_recorded_cases_does_not_start(tmp_path, monkeypatch):
    """A budget that cannot hold a refined level names the deciding recorded cases unconverged, without solving."""
    from kneedesign.loads import check

    monkeypatch.setenv("KNEEDESIGN_CACHE", str(tmp_path / "cache"))
    real, starts = check.analyse_part, []

    def spy(*args, **kwargs):
        starts.append(len(args) > 10 or kwargs.get("start") is not None)
        return real(*args, **kwargs)

    monkeypatch.setattr(check, "analyse_part", spy)
    r = check.check_design(load_design(), None, tmp_path / "o", log=_random_log(20, seed=5), required_sf=5.0,
                           pictures=False, time_budget_s=0.5).report
    assert not any(starts) and r["mesh"]["refined_for_recorded"] == []
    assert [n for n in r["mesh"]["recorded_unconverged"] if not n.endswith("/shin")] == [
        c["name"] for c in r["cases"] if c["name"].startswith("recorded:") and not c["name"].endswith("/shin")
        and min(c["safety_factor"], c["fatigue_safety_factor"] or float("inf")) < 10.0]
    assert r["mesh"]["stopped"]["bracket"] == "time" and r["mesh"]["converged"] is False


def test_the_wheel_load_takes_the_axles_whole_flats_between_the_wheel_faces(setup):
    """The wheel's load region is the hex axle's six flats between the wheel faces, whatever the mesh: its area is
    6 x (2 a / sqrt 3) x the wheel width on the part's surface and on a finer one (before FEA_VERSION 6 a radius
    through the flats took strips of them, whose rims moved with the mesh, and spacer-face triangles)."""
    import math

    from kneedesign.geometry.parts import BRACKET_PART
    from kneedesign.geometry.wheel import hub_bore_radius_m
    from kneedesign.loads import check

    d = setup.design.with_(bracket_axle_fillet_radius_m=0.0)  # the sharp root (the shipped axle's is filleted)
    sharp = check.knee_setup(d)
    _, (wheel, _) = check.bracket_regions(sharp)
    a = hub_bore_radius_m(d)
    flats_m2 = 6 * (2 * a / math.sqrt(3)) * d.wheel_width_m
    surface = sharp.parts[BRACKET_PART].mesh
    finer = surface.subdivide().subdivide()
    for m in (surface, finer):
        sel = wheel.select(m.triangles_center)
        assert m.area_faces[sel].sum() == pytest.approx(flats_m2, rel=1e-6)
        normals = m.face_normals[sel]
        assert np.abs(normals[:, 1]).max() < 1e-6  # no face normal to the axle (spacer, cap)
    # with an axle fillet the wheel's relieved bore bears from the fillet's top on: the fillet carries no load
    filleted = check.knee_setup(d.with_(bracket_axle_fillet_radius_m=0.003))
    _, (wheel, _) = check.bracket_regions(filleted)
    m = filleted.parts[BRACKET_PART].mesh.subdivide()
    y = m.triangles_center[wheel.select(m.triangles_center), 1]
    y_in = d.wheel_lateral_offset_m - d.wheel_width_m / 2
    assert y.min() > y_in + 0.003 and y.max() < y_in + d.wheel_width_m
    assert m.area_faces[wheel.select(m.triangles_center)].sum() > 0.9 * flats_m2 * (1 - 0.003 / d.wheel_width_m)


def test_a_level0_mesh_above_the_element_cap_is_refused_naming_the_part_and_nothing_is_written(tmp_path, monkeypatch):
    """The cap guards memory: a part whose level-0 mesh is already above it is not solved (two screening solves of
    254 k-element meshes side by side were OOM-killed), and the check says which part, how many elements, and the
    flag, before writing anything."""
    from kneedesign.errors import GeometryError
    from kneedesign.loads.check import check_design

    monkeypatch.setenv("KNEEDESIGN_CACHE", str(tmp_path / "cache"))
    out = tmp_path / "out"
    with pytest.raises(GeometryError, match=r"^bracket: the level-0 mesh has \d+ elements, above the element cap of "
                                            r"10000 \(--max-elements"):
        check_design(load_design(), None, out, log=_random_log(5, seed=2), pictures=False, max_elements=10_000)
    assert not out.exists()


def test_a_peak_that_rises_at_every_refinement_is_marked_growing():
    """`peak_growing`: a part stopped unconverged whose largest peak rose by more than the convergence tolerance
    at each of its last three refinements (the 200-trial study's trial 152, 15.0 -> 23.9 MPa over 7 levels);
    not a part that converged, one whose rise slows below the tolerance, or one with too few levels."""
    from kneedesign.loads.check import GROWING_LEVELS, growing_note, peak_growing

    def lv(*mpa):
        return [{"max_peak_pa": x * 1e6} for x in mpa]

    trial152 = lv(15.0, 15.7, 16.6, 18.0, 20.1, 21.5, 23.9)
    assert peak_growing(trial152, "elements") and peak_growing(trial152, "time")
    assert not peak_growing(trial152, "converged")
    assert not peak_growing(lv(25.8, 26.1, 25.5, 25.4, 25.3), "elements")  # the shipped bracket's, settling
    assert not peak_growing(lv(15.0, 16.0, 17.0, 17.5), "elements")  # the last rise, 2.9 %, is below 5 %
    assert not peak_growing(trial152[-GROWING_LEVELS:], "elements")  # three levels are two rises
    note = growing_note({"bracket": True, "shin": False})
    assert "bracket" in note and "shin" not in note and "upper bound" in note
    assert growing_note({"bracket": False}) == "" and growing_note(None) == ""



def test_a_peak_at_a_sharp_edges_zone_is_named_and_its_zone_kept_in_the_cache(tmp_path):
    """`sharp_edge_note` names the cases loadcheck.json's mesh marks (none: ""); the zone round sharp concave edges
    (`UnitStresses.edge_zone`) survives the cache, for the finest level and the ones kept beside it."""
    from kneedesign.loads import fea
    from kneedesign.loads.check import sharp_edge_note

    note = sharp_edge_note(["recorded:7.116", "corner:x"])
    assert "2 case(s)" in note and "recorded:7.116" in note and "round the edge" in note
    assert sharp_edge_note([]) == "" and sharp_edge_note(None) == ""
    nodes = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], float)
    tets = np.array([[0, 1, 2, 3], [1, 2, 3, 4]])
    unit = np.zeros((6, 2, 4, 6))
    zone = np.array([True, False])
    us = fea.UnitStresses(nodes, tets, ("r",), np.zeros((1, 3)), unit, zone.copy(), 0.002, zone)
    us.save(tmp_path / "u.npz", [us])
    back, _ = fea.UnitStresses.load(tmp_path / "u.npz")
    np.testing.assert_array_equal(back.edge_zone, zone)
    np.testing.assert_array_equal(back.load_previous(tmp_path / "u.npz")[0].edge_zone, zone)
    assert back.peak(np.eye(6)[0]).at_sharp_edge_zone  # every vertex but the far one is on the zone's element

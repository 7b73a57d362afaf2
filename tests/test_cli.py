"""CLI contract: bad input exits 2 with one line naming parameter, value and range; nothing is written."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def run(args, cwd, env=None):
    return subprocess.run([sys.executable, "-m", "kneedesign.cli", *args], cwd=cwd, capture_output=True,
                          text=True, env=env)


BAD = [
    (["--set", "wheel_colour=red"], ["unknown parameter", "wheel_colour"]),
    (["--set", "wheel_radius_m=abc"], ["wheel_radius_m", "abc", "not a number", "(0.05, 0.2] m"]),
    (["--tilt", "45"], ["shin_tilt_deg", "45", "[-20, 30] deg"]),
    (["--set", "wheel_radius_m=0.05"], ["wheel_radius_m", "0.05", "KFE drive radius"]),
    (["--set", "bracket_wall_thickness_m=0.0005"], ["bracket_wall_thickness_m", "0.0005", "0.0008", "SLS"]),
    (["--set", "bracket_bolt_circle_radius_m=0.044"], ["bracket_bolt_circle_radius_m", "0.044", "cuts the flange edge"]),
]


@pytest.mark.parametrize("args, words", BAD, ids=["unknown", "non-numeric", "tilt", "wheel-radius", "wall", "bolt-circle"])
def test_bad_input_exits_2_with_one_line_and_writes_nothing(tmp_path, args, words):
    out = tmp_path / "out"
    r = run(["build", *args, "--out", str(out)], cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    for w in words:
        assert w in lines[0]
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_a_part_that_fails_to_become_a_manifold_exits_2(tmp_path, monkeypatch, capsys):
    import manifold3d as mf

    import kneedesign.geometry.parts as parts
    from kneedesign.cli import main

    monkeypatch.setattr(parts, "wheel_solid", lambda d: (mf.Manifold(), []))  # the registry's wheel row
    out = tmp_path / "out"
    rc = main(["build", "--out", str(out), "--no-render", "--no-cache", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and "knee_wheel" in err[0]
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir()] == []


def test_config_file_unknown_key_names_file_and_line(tmp_path):
    cfg = tmp_path / "my.toml"
    cfg.write_text('preset = "paper"\nwheel_radius_m = 0.11\nspokes = 5\n')
    r = run(["build", "--config", str(cfg), "--out", str(tmp_path / "o")], cwd=tmp_path)
    assert r.returncode == 2
    assert f"{cfg}:3:" in r.stderr and "spokes" in r.stderr


def test_params_lists_every_parameter_with_unit_default_and_range(tmp_path):
    from kneedesign.params import PARAMS

    r = run(["params", "--json"], cwd=tmp_path)
    assert r.returncode == 0
    rows = {row["name"]: row for row in json.loads(r.stdout)}
    assert set(rows) == set(PARAMS)
    assert rows["shin_tilt_deg"]["unit"] == "deg" and rows["shin_tilt_deg"]["range"] == "[-20, 30] deg"
    assert rows["wheel_radius_m"]["default"] == 0.10


def test_build_from_another_cwd_writes_the_output_contract(tmp_path):
    out = tmp_path / "o"
    r = run(["build", "--tilt", "7", "--out", str(out), "--no-render", "--quiet"], cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    j = json.loads((out / "design.json").read_text())
    assert j["params"]["shin_tilt_deg"] == 7.0
    assert len(j["hash"]) == 64
    assert {"total_kg", "added_kg", "parts"} <= set(j["mass"])
    assert {"knee_wheel", "knee_bracket", "shin"} <= set(j["mass"]["parts"])
    assert set(j["cog_height_m"]) == {"stand", "crawl"}
    assert [p.name for p in (out / "urdf").iterdir()] == ["anymal_c_knee.urdf"]
    for name in ("knee_wheel", "knee_bracket", "shin"):
        assert (out / "meshes" / f"{name}.stl").is_file()
        assert j["files"]["meshes"][name] == f"meshes/{name}.stl"
    # the default output folder is build/<preset>-<hash8>
    r = run(["build", "--no-render", "--quiet"], cwd=tmp_path)
    assert r.returncode == 0
    assert (tmp_path / "build" / f"paper-{j['hash'][:8]}" / "design.json").is_file()


def test_strict_exits_3_on_a_failed_design_check(tmp_path):
    # a 30 deg tilt swings the shin through the wheel: the parts interfere
    out = tmp_path / "o"
    r = run(["build", "--tilt", "30", "--out", str(out), "--no-render", "--quiet", "--strict"], cwd=tmp_path)
    assert r.returncode == 3, r.stderr
    assert "parts_do_not_interfere" in r.stderr
    r = run(["build", "--tilt", "30", "--out", str(out), "--no-render", "--quiet"], cwd=tmp_path)
    assert r.returncode == 0


def test_readme_parameter_table_is_current():
    from pathlib import Path

    from kneedesign.cli import params_markdown

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    block = text.split("<!-- params:start -->\n", 1)[1].split("\n<!-- params:end -->", 1)[0]
    assert block == params_markdown(), "README parameter table is stale: regenerate with `kneedesign params --markdown`"

"""`kneedesign decompose`: the trade-off table and its argument errors."""

from __future__ import annotations

import os
import subprocess
import sys


def _run(*args: str, cache) -> subprocess.CompletedProcess:
    env = dict(os.environ, KNEEDESIGN_CACHE=str(cache))
    return subprocess.run([sys.executable, "-m", "kneedesign.cli", "decompose", *args], env=env,
                          capture_output=True, text=True, timeout=300)


def test_chosen_sphere_budget_row_and_hulls(tmp_path):
    proc = _run("--part", "knee_wheel", "--spheres", "24", "--no-table", cache=tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    chosen = [line for line in lines if "<- --spheres" in line]
    assert len(chosen) == 1
    cols = chosen[0].split()
    assert cols[0] == "24" and int(cols[1]) <= 24
    assert float(cols[4]) >= 0.99  # tread coverage of the 24-sphere set (allowance <= 4 mm)
    assert any(line.startswith("hulls: ") and "exact" in line for line in lines)


def test_bad_budget_is_one_line_exit_2(tmp_path):
    proc = _run("--part", "shin", "--spheres", "0", cache=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "--spheres 0" in proc.stderr
    proc = _run("--part", "shin", "--spheres", "8", "--max-error", "0.001", cache=tmp_path)
    assert proc.returncode == 2

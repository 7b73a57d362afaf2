"""The gait studies' figures and ranking (kneedesign.studies.gait_plots) from synthetic rows: the statistics
behind them are exact, the files are written, and studies without a gait get none."""

from __future__ import annotations

import math

import pytest

from kneedesign.studies.gait_plots import arm_stats, ranking_markdown, write_gait_plots


def _rows():
    rows = []
    for i, (label, posture, ctrl) in enumerate([("stock", "stand", "trot"), ("paper", "crawl", "crawl")]):
        for slope in (0.0, 20.0):
            for k in range(4):
                fail = ctrl == "trot" and slope == 20.0 and k < 3          # trot: 3 of 4 fail at 20 deg
                rows.append({"design_index": i, "design_label": label, "design_hash": label, "posture": posture,
                             "controller": ctrl, "terrain": "plane", "slope_deg": slope, "status": "ok",
                             "giim_mean_per_s": math.radians(10.0 + k - slope / 2), "base_contact": fail,
                             "tumbled": fail and k == 0, "cog_height_m": 0.5 if ctrl == "trot" else 0.1,
                             "progress_m_s": 0.2, "giim_window_min_rad": math.radians(-5.0 + k),
                             "giim_mean_rad": 0.1, "giim_min_rad": 0.0, "giim_p5_rad": 0.0, "slip_m": 0.0})
    return rows


def test_arm_stats_and_ranking_count_failures_and_average_the_per_second_giim():
    st = {(s["arm"], s["slope_deg"]): s for s in arm_stats(_rows())}
    trot20 = st[("stock: stand trot", 20.0)]
    assert trot20["base_contact"] == 0.75 and trot20["tumbled"] == 0.25 and trot20["failed"] == 0.75
    assert math.degrees(trot20["giim_per_s_rad"]) == pytest.approx(10.0 + 1.5 - 10.0)
    assert st[("paper: crawl crawl", 0.0)]["failed"] == 0.0
    md = ranking_markdown(_rows()).splitlines()
    assert md[2].startswith("| 1 | paper | crawl crawl | 8 | 0.00")          # the crawl ranks first
    assert "| 2 | stock | stand trot | 8 | 0.38 |" in md[3]


def test_write_gait_plots_writes_the_figures_only_for_gait_studies(tmp_path):
    paths = write_gait_plots(_rows(), tmp_path)
    names = sorted(p.name for p in paths)
    assert names == ["cog_vs_giim_gait.png", "gait_giim_vs_slope.png", "gait_ranking.md", "giim_window_min_box.png"]
    assert all(p.stat().st_size > 1000 or p.suffix == ".md" for p in paths)
    held = [dict(r, controller="hold") for r in _rows()]
    assert write_gait_plots(held, tmp_path / "none") == [] and not (tmp_path / "none").exists()

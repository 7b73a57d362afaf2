"""Study figures of the gait studies (issue 15; matplotlib, Agg), written beside the standard ones when a
study runs a gait (``trot``, ``crawl``, ``creep``):

- ``gait_giim_vs_slope.png``: the paper's Fig. 7 style: mean GIIM per second (``giim_mean_per_s``, mean
  over robots, +-1 std band) against slope per arm (design x gait), over bars of the failure ratio
  (base contact, the paper's failure), with the tumble ratio drawn as hatched bars beside them.
- ``cog_vs_giim_gait.png``: mean CoG height against mean GIIM per second, one point per design x gait,
  one panel per slope; the colour is the failure ratio (base contact or tumble), the number beside a point
  its mean progress [m/s] up the slope.
- ``giim_window_min_box.png`` (when the runs are long enough for 2.7 s windows): the paper's Fig. 11, a box
  plot of ``giim_window_min_rad`` per gait and slope, one panel per terrain.
- ``gait_ranking.md``: the arms ranked by failure ratio, then mean GIIM per second (a Markdown table).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from kneedesign.fsutil import write_text
from kneedesign.studies.plots import _save
from kneedesign.studies.summary import groups, series

GAITS = ("trot", "crawl", "creep")
"""The controllers whose studies get these figures."""


def _pyplot():
    """(matplotlib, matplotlib.pyplot) on the Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return matplotlib, plt


def _finish(fig, path: Path) -> Path:
    """Write the figure atomically (kneedesign.studies.plots._save) and close it."""
    _save(fig, Path(path))
    fig.clf()
    import matplotlib.pyplot as plt

    plt.close(fig)
    return Path(path)


def _finite(vals) -> np.ndarray:
    a = np.array([np.nan if v is None else float(v) for v in vals], float)
    return a[np.isfinite(a)]


def _mean(rows: list[dict], key: str) -> float:
    a = _finite(r.get(key) for r in rows)
    return float(a.mean()) if a.size else math.nan


def _frac(rows: list[dict], key: str) -> float:
    return sum(bool(r.get(key)) for r in rows) / len(rows) if rows else math.nan


def _arm(r: dict) -> str:
    return f"{r['design_label']}: {series(r)}"


def arm_stats(rows: list[dict]) -> list[dict]:
    """Per arm (design x series) and slope: n, mean and std of giim_mean_per_s [rad], base-contact, tumble
    and failure (either) ratios, mean CoG height [m], mean progress [m/s], mean window-min GIIM [rad]."""
    out = []
    for label, post in groups(rows):
        rs = [r for r in rows if r["design_label"] == label and series(r) == post]
        for slope in sorted({float(r["slope_deg"]) for r in rs}):
            ss = [r for r in rs if float(r["slope_deg"]) == slope]
            g = _finite(r.get("giim_mean_per_s") for r in ss)
            out.append({"arm": f"{label}: {post}", "label": label, "series": post, "slope_deg": slope, "n": len(ss),
                        "giim_per_s_rad": float(g.mean()) if g.size else math.nan,
                        "giim_per_s_std_rad": float(g.std()) if g.size else math.nan,
                        "base_contact": _frac(ss, "base_contact"), "tumbled": _frac(ss, "tumbled"),
                        "failed": sum(bool(r.get("base_contact")) or bool(r.get("tumbled")) for r in ss) / len(ss),
                        "cog_height_m": _mean(ss, "cog_height_m"), "progress_m_s": _mean(ss, "progress_m_s"),
                        "giim_window_min_rad": _mean(ss, "giim_window_min_rad")})
    return out


def plot_gait_giim_vs_slope(rows: list[dict], path: Path, title: str = "") -> Path:
    matplotlib, plt = _pyplot()
    from matplotlib.patches import Patch

    st = arm_stats(rows)
    arms = list(dict.fromkeys(s["arm"] for s in st))
    cmap = matplotlib.colormaps["tab10"]
    colors = {a: cmap(i % 10) for i, a in enumerate(arms)}
    slopes = np.array(sorted({s["slope_deg"] for s in st}))
    step = float(np.min(np.diff(slopes))) if len(slopes) > 1 else 5.0
    width = 0.8 * step / max(1, 2 * len(arms))
    fig, (ax, axb) = plt.subplots(2, 1, figsize=(8.0, 6.4), sharex=True, gridspec_kw={"height_ratios": (2.2, 1.0)})
    for j, a in enumerate(arms):
        ss = [s for s in st if s["arm"] == a]
        x = np.array([s["slope_deg"] for s in ss])
        m = np.degrees([s["giim_per_s_rad"] for s in ss])
        sd = np.degrees([s["giim_per_s_std_rad"] for s in ss])
        ax.plot(x, m, "-o", ms=4, color=colors[a], label=a, zorder=3)
        ax.fill_between(x, m - sd, m + sd, color=colors[a], alpha=0.15, lw=0)
        off = (2 * j - (2 * len(arms) - 1) / 2 + 0.5) * width
        axb.bar(x + off - width / 2, [s["base_contact"] for s in ss], width=width, color=colors[a], alpha=0.85)
        axb.bar(x + off + width / 2, [s["tumbled"] for s in ss], width=width, color="none", edgecolor=colors[a],
                hatch="///", lw=0.8)
    ax.axhline(0.0, color="0.5", lw=0.7, ls=":")
    ax.set_ylabel("mean GIIM per second [deg] (±1 std over robots)")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize=8, framealpha=0.8)
    axb.set_ylim(0.0, 1.0)
    axb.set_ylabel("failure ratio")
    axb.set_xlabel("slope [deg]")
    axb.set_xticks(slopes)
    axb.grid(alpha=0.3, axis="y")
    axb.legend(handles=[Patch(color="0.4", label="base contact (the paper's failure)"),
                        Patch(facecolor="none", edgecolor="0.4", hatch="///", label="tumble (base tilt > 60°)")],
               loc="upper left", fontsize=8, framealpha=0.8)
    n = max(s["n"] for s in st)
    fig.suptitle(f"{title + ': ' if title else ''}GIIM and failure ratio vs slope under locomotion "
                 f"(up to {n} robots per slope and arm)", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    return _finish(fig, path)


def plot_cog_vs_giim_gait(rows: list[dict], path: Path, title: str = "") -> Path:
    matplotlib, plt = _pyplot()

    st = arm_stats(rows)
    slopes = sorted({s["slope_deg"] for s in st})
    ncol = min(4, len(slopes))
    nrow = math.ceil(len(slopes) / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol + 1.2, 3.8 * nrow), squeeze=False)
    norm = matplotlib.colors.Normalize(0.0, 1.0)
    cmap = matplotlib.colormaps["RdYlGn_r"]
    for i, slope in enumerate(slopes):
        ax = axes[i // ncol][i % ncol]
        ss = [s for s in st if s["slope_deg"] == slope]
        x = np.degrees([s["giim_per_s_rad"] for s in ss])
        y = np.array([s["cog_height_m"] for s in ss])
        ax.scatter(x, y, c=[s["failed"] for s in ss], cmap=cmap, norm=norm, s=36, edgecolor="0.2", lw=0.5, zorder=3)
        for s, xi, yi in zip(ss, x, y):
            if np.isfinite(xi) and np.isfinite(yi):
                ax.annotate(f"{s['progress_m_s']:.2f}", (xi, yi), fontsize=6, xytext=(3, 2), textcoords="offset points")
        ax.set_title(f"slope {slope:g}°", fontsize=10)
        ax.set_xlabel("mean GIIM per second [deg]")
        ax.set_ylabel("mean CoG height [m]")
        ax.grid(alpha=0.3)
    for j in range(len(slopes), nrow * ncol):
        axes[j // ncol][j % ncol].axis("off")
    fig.colorbar(matplotlib.cm.ScalarMappable(norm=norm, cmap=cmap), ax=axes, shrink=0.8,
                 label="failure ratio (base contact or tumble)")
    fig.suptitle(f"{title + ': ' if title else ''}CoG height vs GIIM per design x gait "
                 "(numbers: mean progress up the slope [m/s])", fontsize=10)
    return _finish(fig, path)


def plot_window_min_box(rows: list[dict], path: Path, title: str = "") -> Path:
    matplotlib, plt = _pyplot()

    terrains = list(dict.fromkeys(r.get("terrain") or "plane" for r in rows))
    gaits = list(dict.fromkeys(f"{r['design_label']}: {r['posture']} {r['controller']}" for r in rows))
    slopes = sorted({float(r["slope_deg"]) for r in rows})
    cmap = matplotlib.colormaps["tab10"]
    fig, axes = plt.subplots(1, len(terrains), figsize=(6.0 * len(terrains), 4.6), squeeze=False, sharey=True)
    for t, terrain in enumerate(terrains):
        ax = axes[0][t]
        for g, gait in enumerate(gaits):
            data, pos = [], []
            for k, slope in enumerate(slopes):
                v = _finite(r.get("giim_window_min_rad") for r in rows
                            if (r.get("terrain") or "plane") == terrain and float(r["slope_deg"]) == slope
                            and f"{r['design_label']}: {r['posture']} {r['controller']}" == gait)
                if v.size:
                    data.append(np.degrees(v))
                    pos.append(k * (len(gaits) + 1) + g)
            if data:
                bp = ax.boxplot(data, positions=pos, widths=0.7, patch_artist=True, showfliers=True)
                for b in bp["boxes"]:
                    b.set_facecolor(cmap(g % 10))
                    b.set_alpha(0.6)
        ax.axhspan(-90, 0, color="red", alpha=0.07)
        ax.axhline(0.0, color="0.5", lw=0.7, ls=":")
        ax.set_xticks([k * (len(gaits) + 1) + (len(gaits) - 1) / 2 for k in range(len(slopes))])
        ax.set_xticklabels([f"{s:g}°" for s in slopes])
        ax.set_xlabel("slope (up and down)")
        ax.set_title(terrain, fontsize=10)
        ax.grid(alpha=0.3, axis="y")
    axes[0][0].set_ylabel("min GIIM in 2.7 s windows [deg]")
    from matplotlib.patches import Patch

    axes[0][-1].legend(handles=[Patch(color=cmap(g % 10), alpha=0.6, label=gait) for g, gait in enumerate(gaits)],
                       fontsize=8, loc="lower left")
    fig.suptitle(f"{title + ': ' if title else ''}smallest GIIM per 2.7 s window, per gait and slope", fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    return _finish(fig, path)


def ranking_markdown(rows: list[dict]) -> str:
    """The arms ranked by failure ratio (base contact or tumble), then mean GIIM per second: a Markdown table
    with the per-slope means behind them (progress, CoG)."""
    arms = []
    for label, post in groups(rows):
        rs = [r for r in rows if r["design_label"] == label and series(r) == post]
        failed = sum(bool(r.get("base_contact")) or bool(r.get("tumbled")) for r in rs) / len(rs)
        arms.append((failed, -np.nan_to_num(_mean(rs, "giim_mean_per_s"), nan=-10.0), label, post, rs))
    arms.sort(key=lambda a: (a[0], a[1]))
    lines = ["| rank | design | gait | cases | failure ratio | base contact | tumble | mean GIIM per s [deg] | "
             "mean CoG [m] | mean progress [m/s] |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for i, (failed, _, label, post, rs) in enumerate(arms, 1):
        lines.append(f"| {i} | {label} | {post} | {len(rs)} | {failed:.2f} | {_frac(rs, 'base_contact'):.2f} | "
                     f"{_frac(rs, 'tumbled'):.2f} | {math.degrees(_mean(rs, 'giim_mean_per_s')):.1f} | "
                     f"{_mean(rs, 'cog_height_m'):.3f} | {_mean(rs, 'progress_m_s'):.3f} |")
    return "\n".join(lines) + "\n"


def write_gait_plots(rows: list[dict], plots_dir: Path, title: str = "") -> list[Path]:
    """The gait figures and the ranking of the rows that ran a gait (none when no row did)."""
    rows = [r for r in rows if r.get("controller") in GAITS]
    if not rows:
        return []
    plots_dir = Path(plots_dir)
    plots_dir.mkdir(parents=True, exist_ok=True)
    out = [plot_gait_giim_vs_slope(rows, plots_dir / "gait_giim_vs_slope.png", title),
           plot_cog_vs_giim_gait(rows, plots_dir / "cog_vs_giim_gait.png", title)]
    if _finite(r.get("giim_window_min_rad") for r in rows).size:
        out.append(plot_window_min_box(rows, plots_dir / "giim_window_min_box.png", title))
    md = plots_dir / "gait_ranking.md"
    write_text(md, ranking_markdown(rows))
    return out + [md]

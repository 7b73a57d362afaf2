"""Study figures (matplotlib, Agg): `cog_vs_giim.png` and `giim_vs_slope.png` (and, for studies that run a
gait, the figures of :mod:`kneedesign.studies.gait_plots`).

- cog_vs_giim: mean CoG height above the slope [m] against mean GIIM [deg], one point per
  design x posture, one panel per slope. The Pareto front maximises both: a higher GIIM is safer
  against tumbling, a higher CoG keeps the body clear of the ground (the knee's trade-off is to give
  up height for margin). Front points are ringed and joined.
- giim_vs_slope: mean GIIM [deg] against slope per design x posture (line, +-1 std band), with the
  failure ratio (base contact or tumble) as bars on the right axis, like Fig. 7 of the paper.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from kneedesign.fsutil import replacing
from kneedesign.metrics import metric
from kneedesign.studies.summary import groups, pareto_front, slope_stats

MARKERS = {"stand": "o", "crawl": "s", "crouch": "^"}
LINESTYLES = {"stand": "--", "crawl": "-", "crouch": ":"}
PLOT_FILES = ("cog_vs_giim.png", "giim_vs_slope.png")


def _save(fig, path: Path) -> None:
    with replacing(path) as tmp:  # named after this process: a killed run's leftover is cleaned up later
        fig.savefig(tmp, format="png", dpi=110)


def _colors(labels: list[str]) -> dict[str, tuple]:
    import matplotlib

    cmap = matplotlib.colormaps["tab10" if len(labels) <= 10 else "tab20"]
    return {lab: cmap(i % cmap.N) for i, lab in enumerate(labels)}


def _legend_handles(labels, colors, postures):
    from matplotlib.lines import Line2D

    hs = [Line2D([], [], color=colors[lab], marker="o", ls="", label=lab) for lab in labels]
    hs += [Line2D([], [], color="0.3", marker=MARKERS.get(p.split()[0], "D"), ls="", mfc="none", label=p) for p in postures]
    return hs


def plot_cog_vs_giim(rows: list[dict], path: Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stats = slope_stats(rows)
    slopes = sorted({s.slope_deg for s in stats})
    labels = list(dict.fromkeys(lab for lab, _ in groups(rows)))
    postures = list(dict.fromkeys(p for _, p in groups(rows)))
    colors = _colors(labels)
    n = len(slopes)
    ncol = min(4, n)
    nrow = math.ceil(n / ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.6 * ncol + 0.4, 3.2 * nrow + 1.2), squeeze=False,
                             sharex=True, sharey=True)
    for k, slope in enumerate(slopes):
        ax = axes[k // ncol][k % ncol]
        pts = [s for s in stats if s.slope_deg == slope]
        x = np.degrees([s.giim_mean_rad for s in pts])
        y = np.array([s.cog_height_m for s in pts])
        front = pareto_front(x, y)
        if front.any():
            order = np.argsort(x[front])
            fx, fy = x[front][order], y[front][order]
            ax.plot(fx, fy, "--", color="0.4", lw=0.8, zorder=1)
            ax.plot(fx, fy, "o", ms=10, mfc="none", mec="k", mew=0.7, zorder=2)
        for s, xi, yi in zip(pts, x, y):
            ax.plot(xi, yi, MARKERS.get(s.posture.split()[0], "D"), color=colors[s.label], ms=5, zorder=3)
        ax.axvline(0.0, color="0.6", lw=0.6, ls=":")
        ax.set_title(f"slope {slope:g}°", fontsize=10)
        ax.grid(alpha=0.3)
    for k in range(n, nrow * ncol):
        axes[k // ncol][k % ncol].set_visible(False)
    for c in range(ncol):  # x labels on the lowest visible panel of each column
        last = axes[(max(k for k in range(n) if k % ncol == c)) // ncol][c]
        last.xaxis.set_tick_params(labelbottom=True)
        last.set_xlabel(metric("giim_mean_rad").label())
    for row in axes:
        row[0].set_ylabel(metric("cog_height_m").label())
    from matplotlib.lines import Line2D

    hs = _legend_handles(labels, colors, postures)
    hs.append(Line2D([], [], color="0.4", ls="--", marker="o", mfc="none", mec="k", ms=9, lw=0.8,
                     label="Pareto front (max GIIM, max height)"))
    fig.legend(handles=hs, loc="lower center", ncol=min(5, len(hs)), fontsize=8, frameon=False)
    fig.suptitle(f"{title + ': ' if title else ''}CoG height vs GIIM per design x posture", fontsize=11)
    fig.tight_layout(rect=(0, 0.04 + 0.03 * math.ceil(len(hs) / 5), 1, 0.96))
    _save(fig, Path(path))
    plt.close(fig)
    return Path(path)


def plot_giim_vs_slope(rows: list[dict], path: Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    stats = slope_stats(rows)
    gs = groups(rows)
    labels = list(dict.fromkeys(lab for lab, _ in gs))
    postures = list(dict.fromkeys(p for _, p in gs))
    colors = _colors(labels)
    # Many series: one column per posture, so each panel compares designs within a posture.
    columns = [[g for g in gs if g[1] == p] for p in postures] if len(gs) > 6 and len(postures) > 1 else [gs]
    slopes = np.array(sorted({s.slope_deg for s in stats}))
    step = float(np.min(np.diff(slopes))) if len(slopes) > 1 else 5.0
    ncol = len(columns)
    wide = len(gs) + len(postures) > 8
    fig, axes = plt.subplots(2, ncol, figsize=(6.5 * ncol + (2.5 if wide else 1.0), 6.2), squeeze=False, sharex=True, sharey="row",
                             gridspec_kw={"height_ratios": (2.2, 1.0)})
    for c, col in enumerate(columns):
        ax, axb = axes[0][c], axes[1][c]
        width = 0.8 * step / max(1, len(col))
        for j, (lab, post) in enumerate(col):
            ss = [s for s in stats if s.label == lab and s.posture == post]
            sx = np.array([s.slope_deg for s in ss])
            m = np.degrees([s.giim_mean_rad for s in ss])
            sd = np.degrees([s.giim_std_rad for s in ss])
            fr = np.array([s.failure_ratio for s in ss])
            color = colors[lab]
            ax.plot(sx, m, LINESTYLES.get(post.split()[0], "-"), marker=MARKERS.get(post.split()[0], "D"), ms=4, color=color, zorder=3)
            if len(col) <= 4:
                ax.fill_between(sx, m - sd, m + sd, color=color, alpha=0.15, lw=0, zorder=2)
            off = (j - (len(col) - 1) / 2) * width
            axb.bar(sx + off, np.nan_to_num(fr), width=width, color=color, alpha=0.8)
        ax.axhline(0.0, color="0.5", lw=0.7, ls=":")
        ax.grid(alpha=0.3)
        axb.grid(alpha=0.3, axis="y")
        axb.set_ylim(0.0, 1.0)
        axb.set_xticks(slopes)
        axb.set_xlabel("slope [deg]")
        if ncol > 1:
            ax.set_title(f"{col[0][1]}", fontsize=10)
    axes[0][0].set_ylabel(metric("giim_mean_rad").label() + (" (±1 std)" if all(len(c) <= 4 for c in columns) else ""))
    axes[1][0].set_ylabel("failure ratio\n(base contact or tumble)")
    hs = [Line2D([], [], color=colors[lab], lw=6, label=lab) for lab in labels]
    hs += [Line2D([], [], color="0.3", ls=LINESTYLES.get(p.split()[0], "-"), marker=MARKERS.get(p.split()[0], "D"), label=p) for p in postures]
    fig.suptitle(f"{title + ': ' if title else ''}GIIM and failure ratio vs slope", fontsize=11)
    if len(hs) <= 8:  # few series: the legend fits in the GIIM panel
        axes[0][0].legend(handles=hs, loc="lower left", fontsize=8, framealpha=0.8)
        fig.tight_layout(rect=(0, 0, 1, 0.97))
    else:
        fig.legend(handles=hs, loc="center right", fontsize=8, frameon=False)
        fig.tight_layout(rect=(0, 0, 1 - 2.3 / fig.get_figwidth(), 0.97))
    _save(fig, Path(path))
    plt.close(fig)
    return Path(path)


def write_plots(rows: list[dict], plots_dir: Path, title: str = "") -> list[Path]:
    """Both figures into plots_dir (nothing when no case finished ok)."""
    ok = [r for r in rows if r["status"] == "ok"]
    if not ok:
        return []
    plots_dir = Path(plots_dir)
    # lazy: import cycle, gait_plots imports this module's _save
    from kneedesign.studies.gait_plots import write_gait_plots  # the gait studies' figures (issue 15)

    return [plot_cog_vs_giim(ok, plots_dir / PLOT_FILES[0], title),
            plot_giim_vs_slope(ok, plots_dir / PLOT_FILES[1], title)] + write_gait_plots(ok, plots_dir, title)

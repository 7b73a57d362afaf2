"""Sections of a sweep folder (`results.sqlite`): designs, ranking, the two study figures (plotly), definition."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import InputFileError
from ..fsutil import read_text_input
from ..params import PARAMS
from ..studies.store import RESULTS_DB, STUDY_COPY, ResultStore
from ..studies.summary import SAFE_FAILURE_RATIO, groups, pareto_front, ranking, slope_stats
from .page import Cell, Fact, Section, esc, plotly_figure, table

SYMBOLS = {"stand": "circle", "crawl": "square", "crouch": "diamond"}
DASHES = {"stand": "dash", "crawl": "solid", "crouch": "dot"}
#: plotly's default qualitative colours (D3 category10), one per design
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
           "#17becf")


def read_sweep(folder: Path) -> tuple[str, list[dict]]:
    """(study name, rows) of a sweep folder's results.sqlite, read only when the file exists."""
    db = Path(folder) / RESULTS_DB
    if not db.is_file():
        raise InputFileError(f"{db}: not found (run `kneedesign sweep STUDY.toml --out {folder}` first)")
    with ResultStore(db) as store:
        return store.meta().get("name", Path(folder).name), store.rows()


def _deg(rad: float) -> float:
    return math.degrees(rad) if math.isfinite(rad) else math.nan


def _colors(labels: list[str]) -> dict[str, str]:
    return {lab: PALETTE[i % len(PALETTE)] for i, lab in enumerate(labels)}


def cog_vs_giim_figure(rows: list[dict]):
    """Mean CoG height [m] against mean GIIM [deg] per design x posture, one panel per slope, with the
    Pareto front (maximise both) ringed, as `studies/plots.py` draws it."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    stats = slope_stats(rows)
    slopes = sorted({s.slope_deg for s in stats})
    gs = groups(rows)
    colors = _colors(list(dict.fromkeys(lab for lab, _ in gs)))
    ncol = min(4, len(slopes))
    nrow = math.ceil(len(slopes) / ncol)
    fig = make_subplots(rows=nrow, cols=ncol, shared_xaxes=True, shared_yaxes=True, horizontal_spacing=0.04,
                        vertical_spacing=0.12, subplot_titles=[f"slope {s:g}°" for s in slopes])
    for k, slope in enumerate(slopes):
        r, c = k // ncol + 1, k % ncol + 1
        pts = [s for s in stats if s.slope_deg == slope]
        x = np.array([_deg(s.giim_mean_rad) for s in pts])
        y = np.array([s.cog_height_m for s in pts])
        front = pareto_front(x, y)
        if front.any():
            order = np.argsort(x[front])
            fig.add_trace(go.Scatter(x=x[front][order], y=y[front][order], mode="lines+markers", name="Pareto front",
                                     legendgroup="front", showlegend=k == 0, hoverinfo="skip",
                                     line=dict(color="#666", dash="dash", width=1),
                                     marker=dict(size=15, color="rgba(0,0,0,0)", line=dict(color="#222", width=1))),
                          row=r, col=c)
        for (lab, post) in gs:
            sel = [i for i, s in enumerate(pts) if s.label == lab and s.posture == post]
            if not sel:
                continue
            fig.add_trace(go.Scatter(
                x=x[sel], y=y[sel], mode="markers", name=f"{esc(lab)}, {esc(post)}", legendgroup=f"{lab}|{post}",
                showlegend=k == 0, marker=dict(size=9, color=colors[lab], symbol=SYMBOLS.get(post, "x")),
                hovertemplate=f"{esc(lab)}, {esc(post)}<br>slope {slope:g}°<br>GIIM %{{x:.1f}}°<br>CoG %{{y:.3f}} m"
                              "<extra></extra>"), row=r, col=c)
    for c in range(1, ncol + 1):
        fig.update_xaxes(title_text="mean GIIM [deg]", row=nrow, col=c)
    for r in range(1, nrow + 1):
        fig.update_yaxes(title_text="mean CoG height [m]", row=r, col=1)
    fig.update_xaxes(zeroline=True, zerolinecolor="#bbb", gridcolor="#e6e9ee")
    fig.update_yaxes(gridcolor="#e6e9ee")
    fig.update_layout(template="plotly_white", margin=dict(l=60, r=20, t=50, b=50),
                      legend=dict(orientation="h", y=-0.12 - 0.04 * nrow, x=0),
                      title=dict(text="CoG height against GIIM, per design x posture", x=0, font=dict(size=14)))
    return fig, 320 * nrow + 170


def giim_vs_slope_figure(rows: list[dict]):
    """Mean GIIM [deg] (+-1 std) against slope per design x posture, and the failure ratio (base contact or
    tumble) below, like Fig. 7 of the paper."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    stats = slope_stats(rows)
    gs = groups(rows)
    colors = _colors(list(dict.fromkeys(lab for lab, _ in gs)))
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, row_heights=(0.68, 0.32), vertical_spacing=0.06)
    for lab, post in gs:
        ss = [s for s in stats if s.label == lab and s.posture == post]
        sx = [s.slope_deg for s in ss]
        m = np.array([_deg(s.giim_mean_rad) for s in ss])
        sd = np.array([_deg(s.giim_std_rad) for s in ss])
        name, group, color = f"{esc(lab)}, {esc(post)}", f"{lab}|{post}", colors[lab]
        if len(gs) <= 6:
            fig.add_trace(go.Scatter(x=sx + sx[::-1], y=np.concatenate([m + sd, (m - sd)[::-1]]), mode="lines",
                                     fill="toself",
                                     fillcolor=_rgba(color, 0.15), line=dict(width=0), hoverinfo="skip",
                                     showlegend=False, legendgroup=group), row=1, col=1)
        fig.add_trace(go.Scatter(x=sx, y=m, mode="lines+markers", name=name, legendgroup=group,
                                 line=dict(color=color, dash=DASHES.get(post, "solid")),
                                 marker=dict(symbol=SYMBOLS.get(post, "x"), size=7, color=color),
                                 hovertemplate=f"{name}<br>slope %{{x:g}}°<br>GIIM %{{y:.1f}}°<extra></extra>"),
                      row=1, col=1)
        fig.add_trace(go.Bar(x=sx, y=[s.failure_ratio if math.isfinite(s.failure_ratio) else 0.0 for s in ss],
                             name=name, legendgroup=group, showlegend=False, marker_color=color, opacity=0.85,
                             hovertemplate=f"{name}<br>slope %{{x:g}}°<br>failure ratio %{{y:.2f}}<extra></extra>"),
                      row=2, col=1)
    fig.add_hline(y=0.0, line=dict(color="#999", width=1, dash="dot"), row=1, col=1)
    fig.update_yaxes(title_text="mean GIIM [deg] (±1 std)", row=1, col=1, gridcolor="#e6e9ee")
    fig.update_yaxes(title_text="failure ratio", range=[0, 1], row=2, col=1, gridcolor="#e6e9ee")
    fig.update_xaxes(title_text="slope [deg]", row=2, col=1)
    fig.update_layout(template="plotly_white", barmode="group", margin=dict(l=60, r=20, t=50, b=50),
                      title=dict(text="GIIM and failure ratio (base contact or tumble) against slope", x=0,
                                 font=dict(size=14)), legend=dict(x=1.01, y=1))
    return fig, 560


def _rgba(hex_color: str, alpha: float) -> str:
    r, g, b = (int(hex_color[i:i + 2], 16) for i in (1, 3, 5))
    return f"rgba({r},{g},{b},{alpha})"


def _designs_table(rows: list[dict]) -> str:
    designs: dict[str, dict] = {}
    for r in rows:
        designs.setdefault(r["design_hash"], r)
    names = [n for n in PARAMS if len({repr(d.get(n)) for d in designs.values()}) > 1]
    body = [[Cell(d.get("design_label", ""), ""), Cell(h[:8], "code")] + [Cell(_v(d.get(n)), "num") for n in names]
            for h, d in designs.items()]
    note = ("" if names else '<p class="note">One design.</p>')
    return note + table(["design", "hash"] + [f"{n} [{PARAMS[n].metadata['unit']}]" for n in names], body,
                        numeric=range(2, 2 + len(names)), caption="Designs (the parameters that differ between them)")


def _v(v) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


def sweep_sections(folder: Path) -> list[Section]:
    folder = Path(folder)
    name, rows = read_sweep(folder)
    ok = [r for r in rows if r["status"] == "ok"]
    ranked = ranking(rows) if rows else []
    rank_rows = [[i, Cell(r.label), r.posture, r.n, r.n_bad, _f(r.failure_ratio, ".2f"),
                  "none" if not math.isfinite(r.safe_slope_deg) else f"{r.safe_slope_deg:g}°",
                  _f(_deg(r.giim_mean_rad), ".1f", "°"), _f(_deg(r.giim_p5_rad), ".1f", "°"),
                  _f(r.cog_height_m, ".3f", " m")] for i, r in enumerate(ranked, 1)]
    study = folder / STUDY_COPY
    text = read_text_input(study, "study copy") if study.is_file() else None
    summary = (f"<p>Study <b>{esc(name)}</b>{_description(text)}: {len(rows)} cases, {len(rows) - len(ok)} failed "
               f"simulations, {len({r['design_hash'] for r in rows})} designs.</p>")
    body = [summary, _designs_table(rows) if rows else "",
            table(("#", "design", "posture", "cases", "failed sims", "failure ratio",
                   f"safe slope (≤ {SAFE_FAILURE_RATIO:g})", "mean GIIM", "p5 GIIM", "mean CoG h"), rank_rows,
                  numeric=(0, 3, 4, 5, 6, 7, 8, 9),
                  caption="Design x posture ranked by failure ratio, then safe slope, then mean GIIM")]
    out = [Section("sweep", f"Sweep {name}", "\n".join(body),
                   facts=(Fact("sweep cases", f"{len(ok)}/{len(rows)} ok", "ok" if len(ok) == len(rows) else "bad"),))]
    if ok:
        f1, h1 = cog_vs_giim_figure(ok)
        f2, h2 = giim_vs_slope_figure(ok)
        out.append(Section("sweep-figures", "Sweep figures", plotly_figure(f1, "cog-vs-giim", h1)
                           + plotly_figure(f2, "giim-vs-slope", h2), needs_plotly=True))
    if text is not None:
        out.append(Section("study", "Study definition", f"<pre>{esc(text)}</pre>"))
    return out


def _description(study_text: str | None) -> str:
    import tomllib

    try:
        d = tomllib.loads(study_text or "").get("study", {}).get("description")
    except tomllib.TOMLDecodeError:
        return ""
    return f" ({esc(d)})" if isinstance(d, str) and d else ""


def _f(v: float, spec: str, unit: str = "") -> str:
    return "n/a" if not math.isfinite(v) else format(v, spec) + unit

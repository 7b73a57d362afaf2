"""Sections of an optimisation folder (`finalists.json`, `trials.csv`): the search, the Pareto front and the
hypervolume (plotly), the finalists with their converged checks and gains over the baseline, the definition.

Everything is read from the files `kneedesign optimize` wrote (no Optuna import): trials.csv for the trials
and finalists.json for the verification; the hypervolume is recomputed from trials.csv with the optimiser's
own `optimize.front` functions, so it is the curve of plots/hypervolume.png.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from ..errors import InputFileError
from ..fsutil import read_text_input
from ..optimize.front import hypervolume_history, losses
from ..params import PARAMS
from .page import Cell, Fact, Section, esc, plotly_figure, table

FINALISTS_JSON = "finalists.json"
TRIALS_CSV = "trials.csv"
#: metric -> (axis label, factor from SI to the shown unit)
SHOWN = {"added_mass_kg": ("added mass [g]", 1000.0), "total_mass_kg": ("robot mass [kg]", 1.0),
         "min_safety_factor": ("min safety factor", 1.0), "giim_mean_rad": ("mean GIIM [deg]", 180 / math.pi),
         "giim_min_rad": ("min GIIM [deg]", 180 / math.pi), "cog_height_crawl_m": ("crawl CoG height [mm]", 1000.0),
         "min_wall_m": ("thinnest wall [mm]", 1000.0)}


def _num(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def read_optimization(folder: Path) -> tuple[dict, list[dict]]:
    """(finalists.json content, trials.csv rows) of an optimisation folder; InputFileError when damaged."""
    folder = Path(folder)
    path = folder / FINALISTS_JSON
    try:
        summary = json.loads(read_text_input(path, "optimisation summary"))
        if not isinstance(summary, dict) or not isinstance(summary.get("objectives"), list):
            raise ValueError("no objectives")
        for k in ("finalists", "dropped", "trials"):
            summary[k]  # noqa: B018 - present
    except (ValueError, KeyError) as e:
        raise InputFileError(f"{path}: not an optimisation summary of `kneedesign optimize` ({e})") from None
    trials = folder / TRIALS_CSV
    if not trials.is_file():
        raise InputFileError(f"{trials}: not found (rerun `kneedesign optimize` on this folder to write it)")
    with open(trials, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    if rows and not {"number", "state", "feasible"} <= set(rows[0]):
        raise InputFileError(f"{trials}: not a trials table of `kneedesign optimize` (no number/state/feasible)")
    return summary, rows


def _fmt(v, spec: str = ".3g", scale: float = 1.0, unit: str = "") -> str:
    x = _num(v)
    return "n/a" if not math.isfinite(x) else format(x * scale, spec) + unit


def _gain(v) -> Cell:
    x = _num(v)
    if not math.isfinite(x):
        return Cell("n/a", "muted")
    return Cell(f"{x:+.1f} %", "ok" if x > 0 else ("bad" if x < 0 else ""))


def _metric(r: dict, k: str) -> float:
    return _num(r.get(k)) * SHOWN[k][1]


def front_figure(summary: dict, rows: list[dict]):
    """Mass against SF (and against GIIM when the trials have it): every complete trial, coloured by
    feasibility, the feasible Pareto front ringed, the finalists' screening -> converged moves and the
    baseline (converged)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    done = [r for r in rows if r["state"] == "COMPLETE"]
    ys = [k for k in ("min_safety_factor", "giim_mean_rad") if any(math.isfinite(_num(r.get(k))) for r in done)]
    x = "added_mass_kg"
    fig = make_subplots(rows=1, cols=max(1, len(ys)), horizontal_spacing=0.1)
    req = summary.get("required_safety_factor")
    for c, y in enumerate(ys, 1):
        first = c == 1
        for name, sel, marker in (
                ("infeasible", [r for r in done if r["feasible"] != "True"], dict(symbol="x", size=7, color="#999")),
                ("feasible", [r for r in done if r["feasible"] == "True"], dict(size=8, color="#1f77b4")),
                ("Pareto front (feasible)", [r for r in done if r["feasible"] == "True" and r["pareto_rank"] == "0"],
                 dict(size=15, color="rgba(0,0,0,0)", line=dict(color="#d62728", width=2)))):
            pts = [(r, _metric(r, x), _metric(r, y)) for r in sel]
            pts = [p for p in pts if math.isfinite(p[1]) and math.isfinite(p[2])]
            fig.add_trace(go.Scatter(
                x=[p[1] for p in pts], y=[p[2] for p in pts], mode="markers", name=name, legendgroup=name,
                showlegend=first, marker=marker, text=[f"trial {esc(p[0]['number'])}: {esc(p[0].get('reason', ''))}"
                                                      for p in pts],
                hovertemplate=f"%{{text}}<br>{SHOWN[x][0]} %{{x:.1f}}<br>{SHOWN[y][0]} %{{y:.3g}}<extra></extra>"),
                row=1, col=c)
        fx, fy, sx, sy, labels = [], [], [], [], []
        for e in summary["finalists"]:
            conv, scr = e.get("converged") or {}, e.get("screening") or {}
            cx, cy = _metric(conv, x), _metric(conv, y)
            if not (math.isfinite(cx) and math.isfinite(cy)):
                continue
            fx.append(cx)
            fy.append(cy)
            sx.append(_metric(scr, x))
            sy.append(_metric(scr, y))
            labels.append(f"finalist {e.get('rank')} (trial {e.get('trial')})")
        for a, b, c0, d0 in zip(sx, sy, fx, fy):
            fig.add_trace(go.Scatter(x=[a, c0], y=[b, d0], mode="lines", line=dict(color="goldenrod", width=1),
                                     showlegend=False, hoverinfo="skip"), row=1, col=c)
        fig.add_trace(go.Scatter(x=fx, y=fy, mode="markers+text", name="finalist (converged)", legendgroup="fin",
                                 showlegend=first, text=[str(i + 1) for i in range(len(fx))],
                                 textposition="top right", customdata=labels,
                                 marker=dict(symbol="star", size=16, color="goldenrod", line=dict(color="#000", width=1)),
                                 hovertemplate="%{customdata}<br>%{x:.1f}, %{y:.3g}<extra></extra>"), row=1, col=c)
        bm = (summary.get("baseline") or {}).get("metrics") or {}
        bx, by = _metric(bm, x), _metric(bm, y)
        if math.isfinite(bx) and math.isfinite(by):
            fig.add_trace(go.Scatter(x=[bx], y=[by], mode="markers", name="baseline (converged)", legendgroup="base",
                                     showlegend=first, marker=dict(symbol="diamond", size=11, color="#000"),
                                     hovertemplate="baseline<br>%{x:.1f}, %{y:.3g}<extra></extra>"), row=1, col=c)
        if y == "min_safety_factor" and isinstance(req, (int, float)):
            fig.add_hline(y=req, line=dict(color="#2ca02c", dash="dot", width=1), row=1, col=c)
        fig.update_xaxes(title_text=SHOWN[x][0], row=1, col=c, gridcolor="#e6e9ee")
        fig.update_yaxes(title_text=SHOWN[y][0], row=1, col=c, gridcolor="#e6e9ee")
    fig.update_layout(template="plotly_white", margin=dict(l=60, r=20, t=50, b=50), legend=dict(orientation="h", y=-0.2),
                      title=dict(text=f"Trials ({summary.get('fea_level', '?')} FEA) and the verified finalists; the "
                                      f"dotted line is the required SF", x=0, font=dict(size=14)))
    return fig, 520


def hypervolume_figure(summary: dict, rows: list[dict]):
    """Hypervolume of the feasible front against trial number (the optimiser's normalisation)."""
    import plotly.graph_objects as go

    objectives = [(str(k), str(d)) for k, d in summary["objectives"]]
    done = [r for r in rows if r["state"] == "COMPLETE"]
    done.sort(key=lambda r: _num(r["number"]))
    vals = np.array([[_num(r.get(k)) for k, _ in objectives] for r in done], float).reshape(len(done), len(objectives))
    for j, (_, d) in enumerate(objectives):  # an objective not computed is its direction's worst, as scored
        vals[np.isnan(vals[:, j]), j] = math.inf if d == "min" else -math.inf
    hv = hypervolume_history(losses(vals, [d for _, d in objectives]), np.array([r["feasible"] == "True" for r in done]))
    fig = go.Figure(go.Scatter(x=[int(_num(r["number"])) for r in done], y=hv, mode="lines", line_shape="hv",
                               name="hypervolume", hovertemplate="trial %{x}<br>hypervolume %{y:.3f}<extra></extra>"))
    fig.update_layout(template="plotly_white", margin=dict(l=60, r=20, t=50, b=50),
                      xaxis=dict(title="trial number", gridcolor="#e6e9ee"),
                      yaxis=dict(title="hypervolume (normalised; reference = nadir + 10 %)", gridcolor="#e6e9ee"),
                      title=dict(text="Hypervolume of the feasible front: " + " / ".join(f"{k} {d}" for k, d in objectives),
                                 x=0, font=dict(size=14)))
    return fig, 360, float(hv[-1]) if len(hv) else 0.0


def _finalists_table(summary: dict, space: list[str]) -> str:
    gains = sorted({k for e in summary["finalists"] for k in (e.get("gain_pct") or {})})
    head = (["rank", "trial", "design"] + space
            + ["SF screening", "SF converged", "screening error", "converged", "added mass", "mean GIIM"]
            + [f"gain {k}" for k in gains])
    body = []
    for e in summary["finalists"] + summary["dropped"]:
        conv, scr = e.get("converged") or {}, e.get("screening") or {}
        kept = "rank" in e
        sf = _num(conv.get("min_safety_factor"))
        req = summary.get("required_safety_factor")
        trial = f"{e.get('trial')} ({e['enqueued']})" if e.get("enqueued") else e.get("trial")
        row = [Cell(e["rank"] if kept else "dropped", "" if kept else "bad", e.get("reason", "")), trial,
               Cell(str(e.get("design_hash") or "")[:8], "code")]
        row += [_fmt((e.get("params") or {}).get(k), ".4g") for k in space]
        row += [_fmt(scr.get("min_safety_factor"), ".2f"),
                Cell(_fmt(sf, ".2f"), "ok" if isinstance(req, (int, float)) and sf >= req else "bad"),
                "n/a" if e.get("sf_error") is None else f"{100 * e['sf_error']:+.1f} %",
                {1.0: "yes", 0.0: "no (time budget)"}.get(_num(conv.get("fea_converged")), "n/a"),
                _fmt((conv or scr).get("added_mass_kg"), "+.1f", 1000.0, " g"),
                _fmt((conv or scr).get("giim_mean_rad"), ".1f", 180 / math.pi, "°")]
        row += [_gain((e.get("gain_pct") or {}).get(k)) for k in gains]
        body.append(row)
    n = len(space)
    return table(head, body, numeric=(1, *range(3, 3 + n + 6 + len(gains))),
                 caption="Finalists ranked by the primary objective with converged values (gains over the baseline: "
                         "positive is better); dropped ones below, with their reason")


def _space(rows: list[dict]) -> list[str]:
    return [k for k in (rows[0] if rows else {}) if k in PARAMS]


def optimization_sections(folder: Path) -> list[Section]:
    folder = Path(folder)
    summary, rows = read_optimization(folder)
    tr = summary["trials"]
    name = summary.get("study", folder.name)
    base = summary.get("baseline") or {}
    bm = base.get("metrics") or {}
    req = summary.get("required_safety_factor")
    err = summary.get("screening_error") or {}
    best = summary["finalists"][0] if summary["finalists"] else None
    text = (f"<p>Study <b>{esc(name)}</b>: {esc(tr.get('complete'))} complete trials ({esc(tr.get('feasible'))} "
            f"feasible, {esc(tr.get('failed'))} failed), {esc(tr.get('front'))} on the feasible front; objectives "
            + ", ".join(f"<code>{esc(k)}</code> {esc(d)}" for k, d in summary["objectives"])
            + f"; trials use the {esc(summary.get('fea_level', '?'))} FEA"
            + (f" against SF ≥ {esc(summary.get('screening_safety_factor'))}, finalists are checked converged "
               f"against SF ≥ {esc(req)}" if req is not None else "") + ".</p>")
    if bm:
        text += (f"<p>Baseline (converged): added mass {esc(_fmt(bm.get('added_mass_kg'), '+.1f', 1000.0, ' g'))}"
                 f", min SF {esc(_fmt(bm.get('min_safety_factor'), '.2f'))}, mean GIIM "
                 f"{esc(_fmt(bm.get('giim_mean_rad'), '.1f', 180 / math.pi, '°'))}.</p>")
    if err.get("n"):
        text += (f"<p>Screening against converged SF on {esc(err['n'])} verified designs: mean |error| "
                 f"{100 * _num(err.get('mean_abs')):.1f} %, from {100 * _num(err.get('min')):+.1f} % to "
                 f"{100 * _num(err.get('max')):+.1f} %; a screening SF of "
                 f"{esc(_fmt(err.get('needed_screening_safety_factor'), '.2f'))} would have guaranteed the required one "
                 f"on them.</p>")
    rec = summary.get("recommended")
    if rec:
        text += (f"<p>Recommended: trial {esc(rec.get('trial'))}"
                 + (f", the <code>{esc(rec['enqueued'])}</code> preset" if rec.get("enqueued") else "")
                 + f" (design <code>{esc(str(rec.get('design_hash') or '')[:16])}</code>): the best verified "
                 f"<code>{esc(rec.get('objective'))}</code>.</p>")
    tm = summary.get("timings") or {}
    if tm:
        text += ("<p>Time: " + ", ".join(f"{esc(k)} {_num(v):.0f} s" for k, v in tm.items() if math.isfinite(_num(v)))
                 + ".</p>")
    space = _space(rows)
    body = [text, _finalists_table(summary, space)]
    facts = [Fact("trials", f"{tr.get('feasible')}/{tr.get('complete')} feasible",
                  "ok" if tr.get("feasible") else "bad")]
    if best is not None:
        sf = _num((best.get("converged") or {}).get("min_safety_factor"))
        facts.append(Fact("best finalist SF (converged)", _fmt(sf, ".2f"),
                          "ok" if isinstance(req, (int, float)) and sf >= req else ""))
        g = (best.get("gain_pct") or {}).get("added_mass_kg")
        if g is not None:
            facts.append(Fact("mass gain over baseline", f"{_num(g):+.1f} %"))
    else:
        facts.append(Fact("verified finalists", "none", "bad"))
    out = [Section("optimization", f"Optimisation {name}", "\n".join(body), facts=tuple(facts))]
    if any(r["state"] == "COMPLETE" for r in rows):
        f1, h1 = front_figure(summary, rows)
        f2, h2, _ = hypervolume_figure(summary, rows)
        out.append(Section("optimization-figures", "Pareto front and hypervolume",
                           plotly_figure(f1, "pareto-front", h1) + plotly_figure(f2, "hypervolume", h2),
                           needs_plotly=True))
    study = folder / "study.toml"
    if study.is_file():
        out.append(Section("optimization-study", "Study definition", f"<pre>{esc(read_text_input(study, 'study copy'))}</pre>"))
    return out

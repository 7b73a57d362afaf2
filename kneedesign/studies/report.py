"""`kneedesign report OUT`: rewrite the CSV and figures of a study folder and print the ranked designs."""

from __future__ import annotations

import math
from pathlib import Path

from kneedesign.errors import InputFileError
from kneedesign.fsutil import clean_stale_temps
from kneedesign.metrics import metric
from kneedesign.studies.plots import write_plots
from kneedesign.studies.store import RESULTS_CSV, RESULTS_DB, ResultStore, all_columns, write_csv
from kneedesign.studies.summary import SAFE_FAILURE_RATIO, Ranked, ranking


def _fmt(v: float, spec: str, scale: float = 1.0, unit: str = "") -> str:
    return "n/a" if not math.isfinite(v) else format(v * scale, spec) + unit


def ranked_table(ranked: list[Ranked], title: str = ""):
    from rich.table import Table

    t = Table(title=title or None)
    for col, just in (("#", "right"), ("design", "left"), ("posture", "left"), ("cases", "right"),
                      ("failed sims", "right"), ("failure ratio", "right"),
                      (f"safe slope (<= {SAFE_FAILURE_RATIO:g})", "right"), (metric("giim_mean_rad").title, "right"),
                      (metric("giim_p5_rad").title, "right"), (metric("cog_height_m").title, "right")):
        t.add_column(col, justify=just)
    for i, r in enumerate(ranked, 1):
        t.add_row(str(i), r.label, r.posture, str(r.n), str(r.n_bad), _fmt(r.failure_ratio, ".2f"),
                  "none" if not math.isfinite(r.safe_slope_deg) else f"{r.safe_slope_deg:g}°",
                  _fmt(r.giim_mean_rad, ".1f", 180 / math.pi, "°"), _fmt(r.giim_p5_rad, ".1f", 180 / math.pi, "°"),
                  _fmt(r.cog_height_m, ".3f", unit=" m"))
    return t


def report(out: Path, plots: bool = True, console=None) -> list[Ranked]:
    """Regenerate OUT/results.csv and OUT/plots/, print and return the ranking."""
    out = Path(out)
    db = out / RESULTS_DB
    if not db.is_file():
        raise InputFileError(f"{db}: not found (run `kneedesign sweep STUDY.toml --out {out}` first)")
    for folder in (out, out / "plots"):  # temporaries of killed runs (dead processes only)
        clean_stale_temps(folder)
    with ResultStore(db) as store:
        rows = store.rows()
        name = store.meta().get("name", out.name)
    write_csv(rows, out / RESULTS_CSV, [n for n, _ in all_columns()])
    ok = [r for r in rows if r["status"] == "ok"]
    if plots and ok:
        write_plots(rows, out / "plots", title=name)
    ranked = ranking(rows) if rows else []
    from rich.console import Console

    console = console or Console(width=150)
    console.print(ranked_table(ranked, f"{name}: {len(rows)} cases, {len(rows) - len(ok)} failed simulations"))
    return ranked

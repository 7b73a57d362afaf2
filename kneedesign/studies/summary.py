"""Aggregate study rows: per design x posture x slope, and a ranking of design x posture (a
"posture" here is its :func:`series`: the posture, with its controller and terrain when not the defaults).

Failure (as in the paper's Fig. 7) is a base contact or a tumble. Ratios and means use the cases
whose simulation finished (`status == "ok"`); diverged and errored cases are counted apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kneedesign.metrics import aggregate, metric

SAFE_FAILURE_RATIO = 0.1
"""A slope counts as safe for a design x posture while at most this fraction of its cases fail."""


@dataclass(frozen=True)
class SlopeStat:
    """Statistics of one design x posture at one slope (angles in radians, except slope_deg)."""

    label: str
    posture: str
    slope_deg: float
    n: int
    n_ok: int
    giim_mean_rad: float  # mean over ok cases of the per-case mean GIIM
    giim_std_rad: float
    giim_min_rad: float
    cog_height_m: float
    failure_ratio: float  # base contact or tumble, among ok cases
    slip_mean_m: float


@dataclass(frozen=True)
class Ranked:
    """One design x posture over the whole study."""

    label: str
    posture: str
    n: int
    n_ok: int
    n_bad: int  # diverged or error
    failure_ratio: float
    giim_mean_rad: float
    giim_p5_rad: float  # 5th percentile over cases of the per-case 5th-percentile GIIM
    cog_height_m: float
    safe_slope_deg: float  # highest slope up to which every slope has failure ratio <= SAFE_FAILURE_RATIO
    design_hash: str


def _failed(r: dict) -> bool:
    return bool(r.get("base_contact")) or bool(r.get("tumbled"))


def _agg(name: str, rows: list[dict]) -> float:
    """The registry's study summary of metric ``name`` over ``rows`` (kneedesign.metrics.aggregate)."""
    return aggregate(metric(name), [r.get(name) for r in rows])


def series(r: dict) -> str:
    """A row's posture, with its controller and terrain when they are not the defaults (hold, plane):
    e.g. "crawl", "stand policy", "crawl on crater"."""
    out = r["posture"]
    if r.get("controller") not in (None, "hold"):
        out += f" {r['controller']}"
    if r.get("terrain") not in (None, "plane"):
        out += f" on {r['terrain']}"
    return out


def groups(rows: list[dict]) -> list[tuple[str, str]]:
    """(label, posture) pairs in first-appearance order of design index, then posture."""
    keys = sorted({(r.get("design_index") or 0, r["design_label"], series(r)) for r in rows},
                  key=lambda k: (k[0], k[2]))
    return [(k[1], k[2]) for k in keys]


def slope_stats(rows: list[dict]) -> list[SlopeStat]:
    """One SlopeStat per design x posture x slope, sorted by group then slope."""
    buckets: dict[tuple, list[dict]] = {}
    for r in rows:
        buckets.setdefault((r["design_label"], series(r), float(r["slope_deg"])), []).append(r)
    order = {g: i for i, g in enumerate(groups(rows))}
    out = []
    for (label, posture, slope), rs in sorted(buckets.items(), key=lambda kv: (order[kv[0][:2]], kv[0][2])):
        ok = [r for r in rs if r["status"] == "ok"]
        g = np.array([r["giim_mean_rad"] for r in ok], float)
        out.append(SlopeStat(
            label=label, posture=posture, slope_deg=slope, n=len(rs), n_ok=len(ok),
            giim_mean_rad=_agg("giim_mean_rad", ok), giim_std_rad=float(np.nanstd(g)) if len(ok) else math.nan,
            giim_min_rad=_agg("giim_min_rad", ok), cog_height_m=_agg("cog_height_m", ok),
            failure_ratio=(sum(_failed(r) for r in ok) / len(ok)) if ok else math.nan,
            slip_mean_m=_agg("slip_m", ok)))
    return out


def ranking(rows: list[dict]) -> list[Ranked]:
    """Design x posture ranked by: lower failure ratio, then higher safe slope, then higher mean GIIM."""
    stats = slope_stats(rows)
    out = []
    for label, posture in groups(rows):
        rs = [r for r in rows if r["design_label"] == label and series(r) == posture]
        ok = [r for r in rs if r["status"] == "ok"]
        safe = -math.inf
        for s in (s for s in stats if s.label == label and s.posture == posture):
            if not (s.failure_ratio <= SAFE_FAILURE_RATIO):
                break
            safe = s.slope_deg
        out.append(Ranked(
            label=label, posture=posture, n=len(rs), n_ok=len(ok), n_bad=len(rs) - len(ok),
            failure_ratio=(sum(_failed(r) for r in ok) / len(ok)) if ok else math.nan,
            giim_mean_rad=_agg("giim_mean_rad", ok), giim_p5_rad=_agg("giim_p5_rad", ok),
            cog_height_m=_agg("cog_height_m", ok),
            safe_slope_deg=safe, design_hash=rs[0]["design_hash"]))

    def key(r: Ranked):
        fr = r.failure_ratio if math.isfinite(r.failure_ratio) else 2.0
        g = r.giim_mean_rad if math.isfinite(r.giim_mean_rad) else -10.0
        return (fr, -r.safe_slope_deg, -g)

    return sorted(out, key=key)


def pareto_front(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Boolean mask of the points not dominated when maximising both x and y (NaN never on the front)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    front = np.zeros(len(x), bool)
    for i in np.flatnonzero(ok):
        dominated = ok & (x >= x[i]) & (y >= y[i]) & ((x > x[i]) | (y > y[i]))
        front[i] = not dominated.any()
    return front

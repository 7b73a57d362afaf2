"""Tilt study: free KFE range and minimum clearance against the outward shin tilt, for three wheel radii.

Run from the repository root::

    python studies/tilt_rom/run.py [--radii 0.08 0.10 0.15] [--tilt-max 15] [--step 0.5] [--out DIR]

Every case is the `paper` preset with `shin_tilt_deg` and `wheel_radius_m` overridden. For each it runs
`kneedesign.clearance.clearance_report` (KFE swept with the other joints at zero, front-leg sign
convention) and records the free range, the minimum clearance over the required range, the closest
pair, whether the crawl pose itself is collision-free, and the foot's clearance at the full fold.
Finished cases are cached by design hash in ``DIR/cases/`` (default ``runs/tilt_rom``; rerunning only
computes new ones); ``DIR/results.csv`` holds the table and ``studies/tilt_rom/tilt_rom.png`` the figure.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from kneedesign.clearance import analyse, fold_sign, report_of
from kneedesign.clearance.cli import save_figure
from kneedesign.fsutil import write_text
from kneedesign.params import load_design

HERE = Path(__file__).resolve().parent
#: Bump when the row contents or the clearance method change (old cached rows are then ignored).
CACHE_VERSION = "1"
FIELDS = ("wheel_radius_m", "shin_tilt_deg", "kfe_free_lo_deg", "kfe_free_hi_deg", "full_rom",
          "min_clearance_mm", "closest_pair", "limited_by", "crawl_kfe_deg", "crawl_collision_free",
          "foot_clearance_full_fold_mm")


def foot_clearance_at_fold(an) -> float:
    """Smallest distance [m] of any leg's foot to the rest of the robot at KFE = +-pi (front-leg convention)."""
    best = math.inf
    for leg, res in an.kfe.items():
        sw = res["sweep"]
        others = [sw.names(pr) for pr in sw.pairs if sw.names(pr)[0] != f"{leg}_foot"]
        for q in (-math.pi, math.pi):
            c = sw.clearance_at(fold_sign(leg) * q, exclude=others + list(res["mounting"]))
            best = min(best, c.distance_m)
    return best


def run_case(radius_m: float, tilt_deg: float, cache: Path) -> dict:
    """One design's row (cached by design hash)."""
    d = load_design("paper", overrides={"wheel_radius_m": radius_m, "shin_tilt_deg": tilt_deg})
    path = cache / f"{d.hash}-v{CACHE_VERSION}.json"
    if path.is_file():
        return json.loads(path.read_text())
    an = analyse(d)
    rep = report_of(an)
    lo, hi = rep["kfe_free_range_rad"]
    crawl = rep["poses"]["crawl"]
    row = {
        "wheel_radius_m": radius_m,
        "shin_tilt_deg": tilt_deg,
        "kfe_free_lo_deg": round(math.degrees(lo), 3),
        "kfe_free_hi_deg": round(math.degrees(hi), 3),
        "full_rom": rep["full_rom"],
        "min_clearance_mm": round(rep["min_clearance_m"] * 1000, 3),
        "closest_pair": " - ".join(rep["closest_pair"] or []),
        "limited_by": " | ".join(" - ".join(p) if p else "sweep end" for p in rep["kfe_free_range_limited_by"]),
        "crawl_kfe_deg": None if rep["kfe_poses_rad"]["crawl"] is None
        else round(math.degrees(rep["kfe_poses_rad"]["crawl"]), 3),
        "crawl_collision_free": None if crawl is None else not crawl["collisions"],
        "foot_clearance_full_fold_mm": round(foot_clearance_at_fold(an) * 1000, 3),
    }
    write_text(path, json.dumps(row, sort_keys=True) + "\n")
    return row


def smallest_tilt(rows: list[dict], radius_m: float, key: str = "full_rom") -> float | None:
    """Smallest tilt [deg] from which ``key`` holds at every larger tilt of the study (None if never)."""
    rs = sorted((r for r in rows if r["wheel_radius_m"] == radius_m), key=lambda r: r["shin_tilt_deg"])
    best = None
    for r in reversed(rs):
        if not r[key]:
            break
        best = r["shin_tilt_deg"]
    return best


def plot(rows: list[dict], radii: list[float], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 7), dpi=120, sharex=True)
    styles = ["-o", "--s", ":^"]
    for k, rad in enumerate(radii):
        rs = sorted((r for r in rows if r["wheel_radius_m"] == rad), key=lambda r: r["shin_tilt_deg"])
        t = [r["shin_tilt_deg"] for r in rs]
        # the range is not symmetric (the foot sits ahead of the shin's straight-down line): both ends, as
        # fold angles from the straight leg
        a1.plot(t, [-r["kfe_free_lo_deg"] for r in rs], styles[k % 3], ms=3,
                label=f"flexion end (-), r = {rad * 1000:.0f} mm")
        a1.plot(t, [r["kfe_free_hi_deg"] for r in rs], styles[k % 3], ms=2, alpha=0.5,
                label=f"extension end (+), r = {rad * 1000:.0f} mm")
        a2.plot(t, [r["min_clearance_mm"] for r in rs], styles[k % 3], ms=3, label=f"min clearance, r = {rad * 1000:.0f} mm")
        a2.plot(t, [r["foot_clearance_full_fold_mm"] for r in rs], styles[k % 3], ms=2, alpha=0.5,
                label=f"foot at full fold, r = {rad * 1000:.0f} mm")
        crawl = [r["crawl_kfe_deg"] for r in rs]
        if all(c is not None for c in crawl):
            a1.plot(t, [abs(c) for c in crawl], color="tab:orange", lw=0.8, alpha=0.4 + 0.3 * k,
                    label=f"crawl-pose |KFE|, r = {rad * 1000:.0f} mm")
    a1.axhline(180, color="black", lw=0.8, ls="--", label="required: full fold (180 deg)")
    for ax in (a1, a2):
        ax.axvline(7.0, color="grey", lw=0.8, ls=":")
        ax.grid(alpha=0.3)
    a1.text(7.1, a1.get_ylim()[0] + 1, "paper: 7 deg", fontsize=8, color="grey")
    a1.set_ylabel("free KFE range end [deg]\n(magnitude, front-leg sign)")
    a1.set_title("Knee range of motion against outward shin tilt (paper preset)")
    a1.legend(fontsize=7, loc="lower right")
    a2.set_xlabel("outward shin tilt [deg]")
    a2.set_ylabel("clearance [mm]")
    a2.set_title("min clearance over the required range, and foot to robot at the full fold", fontsize=9)
    a2.legend(fontsize=7, loc="center right")
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--radii", type=float, nargs="+", default=[0.08, 0.10, 0.15], help="wheel radii [m]")
    ap.add_argument("--tilt-max", type=float, default=15.0, help="largest tilt [deg]")
    ap.add_argument("--step", type=float, default=0.5, help="tilt step [deg]")
    ap.add_argument("--out", type=Path, default=HERE.parents[1] / "runs" / "tilt_rom",
                    help="cache and CSV folder (default runs/tilt_rom, not committed)")
    ap.add_argument("--figure", type=Path, default=HERE / "tilt_rom.png", help="PNG to write")
    args = ap.parse_args(argv)
    tilts = np.round(np.arange(0.0, args.tilt_max + 1e-9, args.step), 6)
    cache = args.out / "cases"
    cache.mkdir(parents=True, exist_ok=True)
    rows = []
    for rad in args.radii:
        for t in tilts:
            rows.append(run_case(float(rad), float(t), cache))
            print(f"r={rad:.3f} tilt={t:5.1f}: free [{rows[-1]['kfe_free_lo_deg']:7.2f}, "
                  f"{rows[-1]['kfe_free_hi_deg']:7.2f}] deg, min clearance {rows[-1]['min_clearance_mm']:6.2f} mm, "
                  f"full ROM {rows[-1]['full_rom']}", file=sys.stderr)
    lines = [",".join(FIELDS)]
    for r in rows:
        lines.append(",".join("" if r[f] is None else str(r[f]) for f in FIELDS))
    write_text(args.out / "results.csv", "\n".join(lines) + "\n")
    plot(rows, args.radii, args.figure)
    for rad in args.radii:
        t = smallest_tilt(rows, rad, "full_rom")
        c = smallest_tilt(rows, rad, "crawl_collision_free")
        print(f"wheel r = {rad:.3f} m: smallest tilt with full ROM (and every larger one) = "
              f"{'none in range' if t is None else f'{t:.1f} deg'}; with a collision-free crawl pose = "
              f"{'none in range' if c is None else f'{c:.1f} deg'}")
    print(f"wrote {args.out / 'results.csv'} and {args.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

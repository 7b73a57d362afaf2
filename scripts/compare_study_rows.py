"""Run a subset of a shipped study and compare its rows with a reference run's (issue 19: results do not change).

    python scripts/compare_study_rows.py STUDY.toml REF_DIR OUT_DIR [--every K] [--run | --no-run]

Takes every K-th case of the study's plan (all designs represented when K is small), runs them with
``run_study`` into OUT_DIR (unless --no-run: OUT_DIR already holds them), then compares every stored
metric of each case with the same case_id in REF_DIR/results.sqlite: numbers within 1e-9 (absolute),
everything else equal. Prints the largest difference and exits 1 on any mismatch.
"""

from __future__ import annotations

import argparse
import math
import sqlite3
import sys
from dataclasses import replace
from pathlib import Path

from kneedesign.studies.runner import run_study
from kneedesign.studies.spec import expand, load_study

SKIP = {"wall_s", "finished_at"}  # when and how fast, not what
TOL = 1e-9


def rows(db: Path) -> dict[str, dict]:
    con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
    con.row_factory = sqlite3.Row
    try:
        return {r["case_id"]: dict(r) for r in con.execute("SELECT * FROM cases")}
    finally:
        con.close()


def compare(ref: dict[str, dict], new: dict[str, dict]) -> tuple[int, int, float, int]:
    """(cases compared, mismatching values, largest numeric difference, identical values)."""
    bad, worst, same, n = 0, 0.0, 0, 0
    for cid, row in new.items():
        if cid not in ref:
            continue
        n += 1
        for k, v in row.items():
            if k in SKIP:
                continue
            w = ref[cid].get(k)
            if isinstance(v, float) and isinstance(w, float):
                if math.isnan(v) and math.isnan(w) or v == w:
                    same += 1
                    continue
                d = abs(v - w)
                worst = max(worst, d)
                if not d <= TOL:
                    bad += 1
                    print(f"  {cid[:12]} {k}: {w!r} -> {v!r}")
            elif v == w:
                same += 1
            else:
                bad += 1
                print(f"  {cid[:12]} {k}: {w!r} -> {v!r}")
    return n, bad, worst, same


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", type=Path)
    ap.add_argument("ref", type=Path, help="folder of the reference run (results.sqlite)")
    ap.add_argument("out", type=Path, help="folder for this run")
    ap.add_argument("--every", type=int, default=9, help="run every K-th case of the plan")
    ap.add_argument("--run", action=argparse.BooleanOptionalAction, default=True)
    args = ap.parse_args()
    plan = expand(load_study(args.study))
    sub = replace(plan, cases=plan.cases[::args.every])
    if args.run:
        s = run_study(sub, args.out, progress=False, plots=False)
        print(f"ran {s.n_run} cases in {s.cases_wall_s:.1f} s (builds {s.build_wall_s:.1f} s)")
    ref_db = args.ref / "results.sqlite"
    new = rows(args.out / "results.sqlite")
    n, bad, worst, same = compare(rows(ref_db), new)
    print(f"{n} of {len(new)} cases found in {ref_db}; {same} values identical, {bad} differ by more than {TOL:g}; "
          f"largest numeric difference {worst:.3g}")
    sys.exit(1 if bad or n == 0 else 0)


if __name__ == "__main__":
    main()

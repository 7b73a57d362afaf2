"""Refine the bracket on the recorded cases too: each level's safety factors of every case of a log.

`kneedesign loadcheck` refines the bracket's mesh on the corner cases, then, when a recorded case is below
twice the required factor on that mesh, on from it for the recorded cases too, and reports the last level.
This diagnostic refines on the corner cases and the recorded cases together from level 0 (the recorded loads
as their fatigue equivalents, `check.fatigue_equivalent`, so that the check's governing line, strength /
(2 x required SF), applies to their fatigue safety factor), and prints the worst cases of every level
(fatigue SF for recorded cases, static for corner cases, and where): how a figure moves under refinement.

    python benchmarks/loadcheck_recorded_refine.py --loads studies/loads/crawl_uphill20.csv [--set K=V ...]
        [--time-budget S] [--max-levels N] [--json OUT]

Measured on the crawl's 20 deg log (2026-12-17, flange 12.5 mm, clamp 42 mm, shipped otherwise; levels 0-4):
the arm root's 7.116 s sample settles (fatigue 2.15, 2.07, 2.05, 2.02, 2.01), while the walking knee-wheel
samples' peaks at the hex axle's root on the spacer face (1.7 mm outboard of it, the edge of its singular
zone) drop from 3.21 to 1.60, 1.44, 1.33, 1.35 (8.812 s); the 30 deg slope corner case there from 7.59 to
3.49. On the shipped bracket the 7.116 s sample reads 1.73 at level 0 (the figure `loadcheck` reports, 1.72,
on ~3 mm elements beside a bolt), then moves to the arm root: 1.86, 1.87, 1.85, 1.85; its axle root 1.37.
Those were FEA_VERSION 5 figures, whose wheel load moved with the mesh (strips of the axle's flats). With
FEA_VERSION 6 (the whole flats), flange 12.5 / clamp 42 mm: the 8.812 s sample settles at the axle root,
1.61, 1.23, 1.21, 1.25, 1.23; with `--set bracket_axle_fillet_radius_m=0.003` at 1.48, 1.47, 1.46 (converged).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np


def main() -> int:
    from kneedesign.geometry.parts import BRACKET_PART
    from kneedesign.fsutil import write_text
    from kneedesign.loads import check, fea
    from kneedesign.loads.logs import read_log
    from kneedesign.loads.statics import part_loads
    from kneedesign.materials import load_materials
    from kneedesign.params import add_design_options, design_from_args

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loads", type=Path, required=True, help="joint-load log (as `kneedesign loadcheck --loads`)")
    ap.add_argument("--required-sf", type=float, default=2.0, help="required safety factor (default 2)")
    ap.add_argument("--time-budget", type=float, default=900.0, help="refinement budget [s] (default 900)")
    ap.add_argument("--max-levels", type=int, default=4, help="refinement levels after level 0 (default 4)")
    ap.add_argument("--worst", type=int, default=4, help="cases printed per level (default 4)")
    ap.add_argument("--json", type=Path, help="write every level's factors of every case here")
    add_design_options(ap)
    args = ap.parse_args()
    d = design_from_args(args)
    setup = check.knee_setup(d)
    recorded = check.recorded_cases(part_loads(read_log(args.loads), setup.kinematics))
    part = setup.parts[BRACKET_PART]
    mat = load_materials()[part.material]
    su = check.material_strength_pa(mat, "z")
    names, cases = [], []
    for c in check.load_corner_cases():
        for i, v in enumerate(check.corner_variants(c, setup)):
            if v.bracket:
                names.append(f"corner:{c.name}#{i}")
                cases.append(v.bracket)
    for r in recorded:
        if r.bracket:
            names.append(r.name)
            cases.append(check.fatigue_equivalent(r.bracket, su, mat.fatigue_endurance_pa))
    rows = []

    def on_level(model, unit) -> None:
        peaks = unit.peaks(np.array([unit.coefficients(c) for c in cases]))
        row = {n: {"sf": su / p.von_mises_pa, "at_mm": [round(float(x) * 1000, 1) for x in p.location_m]}
               for n, p in zip(names, peaks)}
        rows.append({"elements": model.n_elements, "cases": row})
        worst = sorted(row.items(), key=lambda kv: kv[1]["sf"])[:args.worst]
        print(f"level {len(rows) - 1}: {model.n_elements} elements; "
              + "; ".join(f"{n} {v['sf']:.2f} at {v['at_mm']} mm" for n, v in worst), flush=True)

    fixed, loaded = check.bracket_regions(setup)
    t0 = time.perf_counter()
    res = fea.converge(lambda: fea.tet_mesh(part.mesh, check.LEVEL0_MAX_EDGE_M), mat.youngs_modulus_pa,
                       mat.poisson_ratio, fixed, loaded, cases, time_budget_s=args.time_budget,
                       surfaces=check.bracket_surfaces(setup), governing_stress_pa=su / (2.0 * args.required_sf),
                       max_levels=args.max_levels, on_level=on_level)
    changes = [lv.change if math.isfinite(lv.change) else None for lv in res.levels]
    print(f"converged {res.converged}; changes {['-' if c is None else f'{c:.1%}' for c in changes]}; "
          f"{time.perf_counter() - t0:.0f} s")
    if args.json:  # temp file, then rename
        write_text(args.json, json.dumps({"design_hash": d.hash, "converged": res.converged, "changes": changes,
                                          "levels": rows}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

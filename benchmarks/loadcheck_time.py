"""Time the load check of the default (paper) design: cold converged, cold screening (level-0 meshes) and
warm (an unchanged design with a new log: the cached unit-load stresses are reused), with the phase split
(mesh, assembly, factorisation, solves, stresses, evaluation) summed over the parts' levels; and, with
--variants, the screening check's error against the converged one on the default design and 5 variants.

Goals (issue 17): converged cold <= 15 s, screening <= 3 s, new loads on a cached design <= 1 s (wall). The new
loads come twice: the first log scaled by 1.1 (a heavier robot on the same gait: its samples peak where the cold
check refined, so the cached levels settle them, `fea.settled_on`) and another log (seed 2, x 1.3: some of its
samples peak where the mesh was not refined, and it is refined for them).

    python benchmarks/loadcheck_time.py [--loads FILE] [--keep-cache] [--variants] [--whole-levels]

--whole-levels also runs the converged cold check with each refinement level solved on the whole part (the
default solves it on the elements within `check.SUBMODEL_BUFFER_M` of the refined ones) and prints the largest
difference of a case's peak between the two.

Uses a fresh temporary $KNEEDESIGN_CACHE unless --keep-cache. The default log is synthetic: the stance of
legged_gym with foot forces swinging around a quarter of the weight, torques from statics. The bracket and
the shin are solved side by side in two threads, so the CPU time (all threads) can exceed the wall time; on
a shared machine the wall time is longer than the CPU time, so both are printed with the load average.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def synthetic_log(setup, seed: int, n: int = 400):
    from kneedesign.loads.logs import LEGS, LoadLog
    from kneedesign.loads.statics import torque_from_contact_force

    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.005
    q = np.zeros((n, 4, 3))
    q[:, :2, 1], q[:, 2:, 1], q[:, :2, 2], q[:, 2:, 2] = 0.4, -0.4, -0.8, 0.8
    q += rng.normal(0, 0.05, q.shape)
    w = setup.mass_kg * 9.81
    ff = np.zeros((n, 4, 3))
    for i in range(4):
        ff[:, i, 2] = w / 4 * (1 + 0.9 * np.sin(2 * np.pi * 1.5 * t + i * np.pi / 2))
        ff[:, i, 0] = 0.2 * ff[:, i, 2] * np.cos(2 * np.pi * 1.5 * t)
        ff[:, i, 1] = rng.normal(0, 20, n)
    tau = np.zeros_like(ff)
    for i, leg in enumerate(LEGS):
        kin = setup.kinematics[leg]
        tau[:, i] = torque_from_contact_force(kin, q[:, i], ff[:, i], kin.foot_center_m - [0, 0, kin.foot_radius_m])
    return LoadLog(t, q, tau)


PHASES = ("mesh", "assemble", "factorise", "solve", "stress", "evaluate")
#: the variants of the screening-error table (the default design first; the bolt variant is the first print's
#: 6, against the shipped default's 12 (8 until the second change of 2026-12-18); the thinner walls take smaller
#: fillets, as params.py's bound for the arm-flange fillet requires: 5.6 mm at a 6 mm wall, 7.3 mm at 8 mm)
VARIANTS = ({}, {"bracket_wall_thickness_m": 0.006, "bracket_fillet_radius_m": 0.004},
            {"bracket_wall_thickness_m": 0.008, "bracket_fillet_radius_m": 0.006},
            {"bracket_flange_thickness_m": 0.008}, {"bracket_bolt_count": 6}, {"bracket_fillet_radius_m": 0.003})


def phase_split(details: dict) -> str:
    tot = {k: 0.0 for k in PHASES}
    for m in details["models"].values():
        if m["from_cache"]:
            continue
        for lv in m["levels"]:
            for k in PHASES:
                tot[k] += lv.get("timings", {}).get(k, 0.0)
    tot["evaluate"] += details.get("evaluate_seconds", 0.0)
    return ", ".join(f"{k} {v:.1f}" for k, v in tot.items()) + " s (wall, summed over parts and levels)"


def timed(fn):
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loads", type=Path, help="joint-load log for the cold run (default: synthetic)")
    ap.add_argument("--keep-cache", action="store_true", help="use the normal $KNEEDESIGN_CACHE")
    ap.add_argument("--time-budget", type=float, default=90.0, help="bracket refinement budget [s]")
    ap.add_argument("--variants", action="store_true", help="also measure the screening error on 6 designs")
    ap.add_argument("--whole-levels", action="store_true",
                    help="also run the converged cold check with every refinement level solved whole, and print "
                         "its time and each case's difference from the submodel levels' result")
    ap.add_argument("--supports-levels", type=int, default=0, metavar="N",
                    help="also refine the default bracket N levels with each bolt-support model and print the "
                         "governing corner cases' safety factors per level (mesh independence)")
    args = ap.parse_args()
    if not args.keep_cache:
        os.environ["KNEEDESIGN_CACHE"] = tempfile.mkdtemp(prefix="kneedesign-bench-")
    from kneedesign.loads.check import check_design, knee_setup
    from kneedesign.loads.fea import DEFAULT_PRECISION, SpdFactor
    from kneedesign.loads.logs import read_log
    from kneedesign.params import load_design

    import scipy.sparse as sp

    f = SpdFactor(sp.identity(3, format="csr"), precision=DEFAULT_PRECISION)
    solver = f"{f.name} ({f.precision} precision" + (", then CG to the residual contract)" if f.precision == "single" else ")")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs; factorisation {solver}", flush=True)
    d = load_design()
    setup = knee_setup(d)
    log1 = read_log(args.loads) if args.loads else synthetic_log(setup, seed=1)
    log2 = synthetic_log(setup, seed=2).scaled(1.3)
    out = Path(tempfile.mkdtemp(prefix="kneedesign-loadcheck-"))
    say = lambda s: print("   ", s, flush=True)  # noqa: E731
    kw = dict(progress=say, time_budget_s=args.time_budget)
    runs = [("screening cold", lambda: check_design(d, None, out / "screen", log=log1, screening=True, **kw), 3),
            ("converged cold", lambda: check_design(d, None, out / "cold", log=log1, **kw), 15),
            *([("converged cold, every level whole",
                lambda: check_design(d, None, out / "whole", log=log1, whole_levels=True, **kw), 15)]
              if args.whole_levels else []),
            ("new loads of the same gait, cached",
             lambda: check_design(d, None, out / "same", log=log1.scaled(1.1), pictures=False, **kw), 1),
            ("new loads, cached", lambda: check_design(d, None, out / "warm", log=log2, pictures=False, **kw), 1)]
    results = {}
    for label, fn, goal in runs:
        r, dt, cpu = timed(fn)
        results[label] = r
        m = r.report["mesh"]
        parts = ", ".join(f"{k}: {v['elements']} elements, {'converged' if v['converged'] else 'NOT converged'}, "
                          f"levels {[lv['elements'] for lv in v['levels']]}" for k, v in r.details["models"].items())
        print(f"{label}: {dt:.1f} s wall, {cpu:.1f} s CPU (goal {goal} s wall), load {os.getloadavg()[0]:.1f} | "
              f"{m['elements']} elements, converged {m['converged']} | min SF {r.report['min_safety_factor']:.2f} | "
              f"{parts}\n    phases: {phase_split(r.details)}", flush=True)
    if args.whole_levels:
        sub = {c["name"]: c for c in results["converged cold"].report["cases"]}
        whole = results["converged cold, every level whole"].report
        # the cases the refinement watched: below twice the required factor
        diff = [(sub[c["name"]]["max_von_mises_pa"] / c["max_von_mises_pa"] - 1.0, c["name"]) for c in whole["cases"]
                if min(c["safety_factor"], c["fatigue_safety_factor"] or np.inf) < 2 * whole["required_safety_factor"]]
        diff = diff or [(0.0, "none")]
        worst_diff = max(diff, key=lambda x: abs(x[0]))
        print(f"submodel levels against whole levels: peaks differ by {worst_diff[0]:+.2%} at most ({worst_diff[1]}) "
              f"over the {len(diff)} cases below twice the required factor", flush=True)
    worst = sorted(results["converged cold"].report["cases"], key=lambda c: c["safety_factor"])[:5]
    for c in worst:
        f = c["fatigue_safety_factor"]
        print(f"  {c['name']:40s} {c['max_von_mises_pa'] / 1e6:7.2f} MPa  SF {c['safety_factor']:.2f}"
              f"  fatigue {'-' if f is None else f'{f:.2f}'}")
    if args.variants:
        screening_error(log1, out, args.time_budget)
    if args.supports_levels:
        supports_levels(setup, args.supports_levels)
    print(f"outputs in {out}")
    return 0


def screening_error(log, out: Path, time_budget_s: float) -> None:
    """Per corner case, the screening SF over the converged SF minus 1, on the default design and 5 variants."""
    from kneedesign.loads.check import check_design
    from kneedesign.params import load_design

    print("screening error (SF at level 0 / converged SF - 1) of the corner cases:")
    errors, governing = [], []
    for i, over in enumerate(VARIANTS):
        d = load_design(overrides=over)
        conv = check_design(d, None, out / f"v{i}-conv", log=log, pictures=False, time_budget_s=time_budget_s).report
        scr = check_design(d, None, out / f"v{i}-scr", log=log, pictures=False, screening=True).report
        sf = {c["name"]: c["safety_factor"] for c in conv["cases"] if c["name"].startswith("corner:")}
        sc = {c["name"]: c["safety_factor"] for c in scr["cases"] if c["name"].startswith("corner:")}
        label = ", ".join(f"{k}={v:g}" for k, v in over.items()) or "default"
        print(f"  {label} (converged {conv['mesh']['converged']}):")
        for name, s in sf.items():
            e = sc[name] / s - 1.0
            errors.append(e)
            if s < 2 * conv["required_safety_factor"]:
                governing.append(e)
            print(f"    {name:45s} converged SF {s:6.2f}  screening {sc[name]:6.2f}  error {e:+6.1%}")
    print(f"  worst screening error: {max(errors, key=abs):+.1%} over all corner cases, "
          f"{max(governing, key=abs, default=0.0):+.1%} over those with SF below twice the required; "
          "an optimiser using the screening check should require that much more margin")


def supports_levels(setup, n_levels: int) -> None:
    """Safety factor per refinement level of each corner case below twice the required one, both supports."""
    from kneedesign.loads import check, fea
    from kneedesign.materials import load_materials

    mat = load_materials()[setup.parts["knee_bracket"].material]
    strength = check.material_strength_pa(mat, "z")
    names, loads = [], []
    for c in check.load_corner_cases():
        vs = [v.bracket for v in check.corner_variants(c, setup) if v.bracket]
        names += [f"{c.name}#{i}" for i in range(len(vs))]
        loads += vs
    for supports in check.SUPPORTS:
        fixed, loaded = check.bracket_regions(setup, supports)
        t0, c0 = time.perf_counter(), time.process_time()
        res = fea.converge(lambda: fea.tet_mesh(setup.parts["knee_bracket"].mesh, check.LEVEL0_MAX_EDGE_M),
                           mat.youngs_modulus_pa, mat.poisson_ratio, fixed, loaded, loads, tol=0.0, max_levels=n_levels,
                           surfaces=check.bracket_surfaces(setup), governing_stress_pa=strength / 4.0)
        print(f"supports={supports}: levels {[lv.elements for lv in res.levels]} elements, "
              f"{time.perf_counter() - t0:.0f} s wall, {time.process_time() - c0:.0f} s CPU")
        sf = np.array([[strength / p for p in lv.peaks_pa] for lv in res.levels])  # (levels, cases)
        for case in dict.fromkeys(n.split("#")[0] for n in names):
            cols = [i for i, n in enumerate(names) if n.split("#")[0] == case]
            worst = sf[:, cols].min(axis=1)
            if worst.min() >= 4.0:
                continue
            steps = np.abs(np.diff(worst)) / worst[1:]
            print(f"  {case:35s} SF per level {' '.join(f'{x:5.2f}' for x in worst)}  "
                  f"changes {' '.join(f'{x:5.1%}' for x in steps)}")


if __name__ == "__main__":
    sys.exit(main())

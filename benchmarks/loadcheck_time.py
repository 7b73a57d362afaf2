"""Time the load check of the default (paper) design: cold (meshing, refinement, factorisation) and warm
(an unchanged design with a new log: the cached unit-load stresses are reused).

Goals (issue 7): cold <= 60 s including mesh convergence, warm <= 10 s.

    python benchmarks/loadcheck_time.py [--loads FILE] [--keep-cache]

Uses a fresh temporary $KNEEDESIGN_CACHE unless --keep-cache. The default log is synthetic: the stance of
legged_gym with foot forces swinging around a quarter of the weight, torques from statics. The bracket and
the shin are solved side by side in two threads, so the CPU time (all threads) can exceed the wall time.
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


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loads", type=Path, help="joint-load log for the cold run (default: synthetic)")
    ap.add_argument("--keep-cache", action="store_true", help="use the normal $KNEEDESIGN_CACHE")
    ap.add_argument("--time-budget", type=float, default=90.0, help="bracket refinement budget [s]")
    args = ap.parse_args()
    if not args.keep_cache:
        os.environ["KNEEDESIGN_CACHE"] = tempfile.mkdtemp(prefix="kneedesign-bench-")
    from kneedesign.loads.check import check_design, knee_setup
    from kneedesign.loads.logs import read_log
    from kneedesign.params import load_design

    d = load_design()
    setup = knee_setup(d)
    log1 = read_log(args.loads) if args.loads else synthetic_log(setup, seed=1)
    log2 = synthetic_log(setup, seed=2).scaled(1.3)
    out = Path(tempfile.mkdtemp(prefix="kneedesign-loadcheck-"))
    say = lambda s: print("   ", s, flush=True)  # noqa: E731
    t0, c0 = time.perf_counter(), time.process_time()
    cold = check_design(d, None, out / "cold", log=log1, progress=say, time_budget_s=args.time_budget)
    t_cold, c_cold = time.perf_counter() - t0, time.process_time() - c0
    t0, c0 = time.perf_counter(), time.process_time()
    warm = check_design(d, None, out / "warm", log=log2, progress=say, time_budget_s=args.time_budget)
    t_warm, c_warm = time.perf_counter() - t0, time.process_time() - c0
    for label, r, dt, cpu in (("cold", cold, t_cold, c_cold), ("warm", warm, t_warm, c_warm)):
        m = r.report["mesh"]
        parts = ", ".join(f"{k}: {v['elements']} elements, {'converged' if v['converged'] else 'NOT converged'}, "
                          f"levels {[lv['elements'] for lv in v['levels']]}" for k, v in r.details["models"].items())
        print(f"{label}: {dt:.1f} s wall, {cpu:.1f} s CPU (goal {'60' if label == 'cold' else '10'} s wall) | "
              f"{m['elements']} elements, "
              f"converged {m['converged']} | min SF {r.report['min_safety_factor']:.2f} | {parts}")
    worst = sorted(cold.report["cases"], key=lambda c: c["safety_factor"])[:5]
    for c in worst:
        f = c["fatigue_safety_factor"]
        print(f"  {c['name']:40s} {c['max_von_mises_pa'] / 1e6:7.2f} MPa  SF {c['safety_factor']:.2f}"
              f"  fatigue {'-' if f is None else f'{f:.2f}'}")
    print(f"outputs in {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

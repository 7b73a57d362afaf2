"""Time of one design's full clearance report (goal: <= 2 s on this machine).

Run: ``python benchmarks/clearance_time.py [--preset paper] [--tilt 7] [--repeat 3] [--min-arm-s 10]``.

After a discarded warm-up, each part is repeated until it has lasted ``--min-arm-s`` (10 s) and run
``--repeat`` times; prints the spread (min / median / max, every run) of its wall and CPU (process)
time, beside the machine's load, for
- the report as `build.py` calls it (parts, URDF model and poses handed in), and
- the stand-alone report (it also builds the parts, renders the URDF and solves the poses),
plus the split of the stand-alone time and the number of FCL queries per KFE sweep.
"""

from __future__ import annotations

import argparse
import os
import statistics

os.environ.setdefault("OMP_NUM_THREADS", "1")

from benchlib import add_arm_args, arm, check_arm_args, load_line, spread  # noqa: E402

from kneedesign.clearance import report as R  # noqa: E402
from kneedesign.params import load_design  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--tilt", type=float, default=None, help="shin tilt [deg] (default: the preset's)")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each part at the least (default 3)")
    add_arm_args(ap)
    args = ap.parse_args()
    check_arm_args(ap, args)

    print(load_line(), flush=True)
    over = {} if args.tilt is None else {"shin_tilt_deg": args.tilt}
    d = load_design(args.preset, overrides=over)
    R.clearance_report(d)  # warm-up, discarded: imports, xacro, caches of the libraries

    parts, model = R.model_and_parts(d, None, None)
    stand, crawl, _ = R.design_poses(d, model, parts)
    split = {"parts + URDF": lambda: R.model_and_parts(d, None, None),
             "stand + crawl poses": lambda: R.design_poses(d, model, parts),
             "report (inputs given)": lambda: R.report_of(R.analyse(d, parts, model, (stand, crawl))),
             "stand-alone total": lambda: R.clearance_report(d)}
    print(f"design {d.preset} (tilt {d.shin_tilt_deg:g} deg, hash {d.hash[:8]}); each part repeated for "
          f">= {args.min_arm_s:g} s and >= {args.repeat} runs:", flush=True)
    timed = {}
    for k, fn in split.items():
        timed[k] = a = arm(lambda: (fn(), 1)[1], args.min_arm_s, args.repeat)
        print(f"  {k:24s} wall {spread(a.walls(), '{:.3f}', ' s')}\n  {'':24s} cpu  {spread(a.cpus(), '{:.3f}', ' s')}",
              flush=True)
    an = R.analyse(d, parts, model, (stand, crawl))
    for leg, res in an.kfe.items():
        st = res["sweep"].stats
        print(f"  {leg} KFE sweep: {len(res['sweep'].pairs)} pairs, {st['collide']} collide, "
              f"{st['piece_distance']} piece-distance, {st['exact_distance']} mesh-distance queries")
    goal = statistics.median(timed["report (inputs given)"].walls())
    print(f"goal <= 2 s: report as build.py calls it {goal:.2f} s median "
          f"({'met' if goal <= 2.0 else 'NOT met'}); stand-alone {statistics.median(timed['stand-alone total'].walls()):.2f} s")
    print(load_line())


if __name__ == "__main__":
    main()

"""Time of one design's full clearance report (goal: <= 2 s on this machine).

Run: ``python benchmarks/clearance_time.py [--preset paper] [--tilt 7] [--repeat 3]``.

Prints wall and CPU (process) time, median of ``--repeat`` runs, for
- the report as `build.py` calls it (parts, URDF model and poses handed in), and
- the stand-alone report (it also builds the parts, renders the URDF and solves the poses),
plus the split of the stand-alone time and the number of FCL queries per KFE sweep.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="paper")
    ap.add_argument("--tilt", type=float, default=None, help="shin tilt [deg] (default: the preset's)")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from kneedesign.clearance import report as R
    from kneedesign.params import load_design

    over = {} if args.tilt is None else {"shin_tilt_deg": args.tilt}
    d = load_design(args.preset, overrides=over)
    R.clearance_report(d)  # warm-up: imports, xacro, caches of the libraries

    split = {"parts + URDF": [], "stand + crawl poses": [], "report (inputs given)": [], "stand-alone total": []}
    cpu = {k: [] for k in split}
    for _ in range(args.repeat):
        (parts, model), w1, c1 = _timed(lambda: R._model_and_parts(d, None, None))
        (stand, crawl, _), w2, c2 = _timed(lambda: R._poses(d, model, parts))
        an, w3, c3 = _timed(lambda: R.report_of(R.analyse(d, parts, model, (stand, crawl))))
        _, w4, c4 = _timed(lambda: R.clearance_report(d))
        for k, w, c in zip(split, (w1, w2, w3, w4), (c1, c2, c3, c4)):
            split[k].append(w)
            cpu[k].append(c)
    an = R.analyse(d, parts, model, (stand, crawl))
    print(f"design {d.preset} (tilt {d.shin_tilt_deg:g} deg, hash {d.hash[:8]}), median of {args.repeat}:")
    for k in split:
        print(f"  {k:24s} wall {statistics.median(split[k]):6.3f} s   cpu {statistics.median(cpu[k]):6.3f} s")
    for leg, res in an.kfe.items():
        st = res["sweep"].stats
        print(f"  {leg} KFE sweep: {len(res['sweep'].pairs)} pairs, {st['collide']} collide, "
              f"{st['piece_distance']} piece-distance, {st['exact_distance']} mesh-distance queries")
    goal = statistics.median(split["report (inputs given)"])
    print(f"goal <= 2 s: report as build.py calls it {goal:.2f} s "
          f"({'met' if goal <= 2.0 else 'NOT met'}); stand-alone {statistics.median(split['stand-alone total']):.2f} s")


if __name__ == "__main__":
    main()

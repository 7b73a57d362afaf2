"""Throughput of kneedesign.stability margins: contact sets per second on one core.

Run: ``python benchmarks/margins_throughput.py [--sets 200000] [--chunk 20000] [--nmax 12] [--min-arm-s 10]``.
Sets hold 4 feet plus 0-8 knee/extra points on a tilted plane (NaN-padded to --nmax), with a
random GIA around a 0-35 deg slope. Prints sets per CPU-second (process time, robust to other load on a shared machine) and per
wall-second for margins_batch, and the rate of the per-sample reference margins(). After a discarded
warm-up pass, each is repeated over its sets until it has lasted ``--min-arm-s`` (10 s); the spread over
the passes (min / median / max, every pass) is printed beside the machine's load.
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from benchlib import add_arm_args, arm, check_arm_args, count, load_line, spread  # noqa: E402

from kneedesign.stability import margins, margins_batch  # noqa: E402


def make_sets(rng: np.random.Generator, count: int, n_max: int):
    feet = np.array([[0.45, 0.3, 0.0], [0.45, -0.3, 0.0], [-0.45, 0.3, 0.0], [-0.45, -0.3, 0.0]])
    contacts = np.full((count, n_max, 3), np.nan)
    contacts[:, :4] = feet + rng.normal(scale=0.02, size=(count, 4, 3)) * [1, 1, 0.1]
    extra = rng.integers(0, n_max - 3, count)
    pts = rng.uniform(-0.6, 0.6, (count, n_max - 4, 3)) * [1, 0.6, 0.0]
    mask = np.arange(n_max - 4)[None, :] < extra[:, None]
    contacts[:, 4:][mask] = pts[mask]
    com = np.tile([0.0, 0.0, 0.35], (count, 1)) + rng.normal(scale=0.03, size=(count, 3))
    slope = np.radians(rng.uniform(0, 35, count))
    head = rng.uniform(0, 2 * np.pi, count)
    gia = 9.81 * np.stack([np.sin(slope) * np.cos(head), np.sin(slope) * np.sin(head), -np.cos(slope)], axis=1)
    gia += rng.normal(scale=1.0, size=gia.shape)
    return contacts, com, gia


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", type=int, default=200_000)
    ap.add_argument("--chunk", type=int, default=0, help="sets per margins_batch call (0: all at once)")
    ap.add_argument("--nmax", type=int, default=12)
    ap.add_argument("--single", type=int, default=2_000, help="sets per pass of the per-sample margins()")
    add_arm_args(ap)
    args = ap.parse_args()
    check_arm_args(ap, args)
    if args.sets < 1 or args.chunk < 0 or args.nmax < 5 or args.single < 1:
        ap.error("valid ranges: --sets >= 1, --chunk >= 0, --nmax >= 5, --single >= 1")
    print(load_line(), flush=True)
    rng = np.random.default_rng(0)
    contacts, com, gia = make_sets(rng, args.sets, args.nmax)
    n_valid = (~np.isnan(contacts[..., 0])).sum(axis=1)
    chunk = args.chunk or args.sets

    def batch_pass():
        nonlocal giim
        giim = np.concatenate([margins_batch(contacts[i:i + chunk], com[i:i + chunk], gia[i:i + chunk]).giim
                               for i in range(0, args.sets, chunk)])
        return args.sets

    giim = None
    warm = arm(batch_pass, 0.0)  # warm-up, discarded
    a = arm(batch_pass, args.min_arm_s)
    per_cpu = [p.work / p.cpu_s for p in a.passes]
    print(f"margins_batch: {args.sets} sets, {n_valid.mean():.1f} contacts/set mean (padded to {args.nmax}), "
          f"{chunk} per call; warm-up {warm.wall_s:.2f} s (discarded), then {count(len(a.passes), 'pass', 'passes')} in {a.wall_s:.1f} s:")
    print(f"  sets per CPU-second {spread(per_cpu)}")
    print(f"  sets per wall-second {spread([p.work / p.wall_s for p in a.passes])}")

    k = min(args.single, args.sets)
    rows = [contacts[i][~np.isnan(contacts[i, :, 0])] for i in range(k)]

    def single_pass():
        for i in range(k):
            margins(rows[i], com[i], gia[i])
        return k

    arm(single_pass, 0.0)  # warm-up, discarded
    b = arm(single_pass, args.min_arm_s)
    print(f"margins (per-sample reference): {k} sets per pass, {count(len(b.passes), 'pass', 'passes')} in {b.wall_s:.1f} s: "
          f"{spread([p.work / p.wall_s for p in b.passes])} sets/s")
    print(f"GIIM over the batch: mean {np.degrees(giim.mean()):.2f} deg, negative in {np.mean(giim < 0):.1%}")
    print(load_line())


if __name__ == "__main__":
    main()

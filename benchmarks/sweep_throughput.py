"""Sweep throughput against raw mujoco.rollout on the same cases and threads, in one process.

Two protocols. Each arm lasts at least ``--min-arm-s`` (10 s) of wall time (its cases are run again
until then), a warm-up of every arm on a few cases is run first and discarded, raw and sweep
alternate ``--repeat`` times, and the spread is printed (min / median / max and every run):

1. holds: the paper design standing and crawling on slopes 0-30 deg with mu 0.5 and 1, ``--duration``
   s each, as many cases as a 10 s arm needs (``--cases`` fixes the count); also ``run_cases`` alone
   with the sweep's lanes and batches (the engine without the study layer);
2. paper_fig7: the work users run, a stratified subset of ``studies/paper_fig7.toml``
   (``--fig7-cases``, default 256: every slope x arm, 14 or 15 robots each, the protocol's own first
   seeds; 2304 is the whole protocol).

Raw: the per-case models and initial states the engine builds (rotated gravity, friction, base mass,
elliptic no-creep cones, posture held by position servos, joint noise), copied from the MJCF's own
model (without the engine's contact sensors), stepped by `mujoco.rollout.Rollout` with ``--threads``
threads, 32 cases per call. Sweep: the same cases through `run_study` (margins at the study's
sample_hz, one SQLite row per case) with ``--lanes`` lanes x (threads / lanes) rollout threads; its
time is the study's case time (design builds excluded). Rates are simulated steps per wall second;
the ratio is sweep / raw of each back-to-back pair, median over pairs. The last line is JSON:
``raw_steps_per_s``, ``sweep_steps_per_s``, ``ratio`` (holds, medians) and the same for paper_fig7 as
``fig7_*``, with spreads.

    python benchmarks/sweep_throughput.py [--cases N] [--duration 4] [--threads 2] [--lanes 2]
        [--batch 8] [--repeat 3] [--min-arm-s 10] [--fig7-cases 256 | --no-fig7]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

from benchlib import add_arm_args, arm, check_arm_args, count, load_line, plain_model, raw_rollout, spread

from kneedesign.sim.engine import case_setups, load_model, run_cases
from kneedesign.studies.runner import deal_batches, engine_case, run_study
from kneedesign.studies.spec import Plan, expand, load_study, parse_study
from kneedesign.studies.worker import build_one, design_params

SAMPLE_HZ = 50.0
SLOPES_DEG = (0, 10, 20, 30)
FRICTIONS = (0.5, 1.0)
N_COMBO = 2 * len(SLOPES_DEG) * len(FRICTIONS)
FIG7 = Path(__file__).resolve().parents[1] / "studies" / "paper_fig7.toml"
AUTO_MARGIN = 1.5
"""Auto-sized holds arms aim at this many times --min-arm-s at the warm-up's fastest rate."""


def study_text(seeds: int, duration_s: float, batch: int) -> str:
    return f"""[study]
name = "throughput"
duration_s = {duration_s}
sample_hz = {SAMPLE_HZ}
batch_size = {batch}
[designs]
preset = "paper"
[cases]
posture = ["stand", "crawl"]
slope_deg = {list(SLOPES_DEG)}
friction = {list(FRICTIONS)}
seeds = {seeds}
"""


def stratified(plan: Plan, n: int) -> Plan:
    """``n`` cases of ``plan`` with every (slope, design, posture) stratum represented: n // strata each,
    one more for the first n % strata strata (by slope, then design), each stratum's first cases in plan
    order (for a seeded protocol its first robots). The cases keep their ids and plan order."""
    strata: dict[tuple, list] = {}
    for pc in plan.cases:
        strata.setdefault((pc.slope_deg, pc.design_index, pc.posture), []).append(pc)
    if n >= len(plan.cases):
        return plan
    if n < len(strata):
        raise SystemExit(f"--fig7-cases={n}: valid range [{len(strata)}, {len(plan.cases)}] (one per slope x arm)")
    each, extra = divmod(n, len(strata))
    picked = {pc.case_id for j, key in enumerate(sorted(strata)) for pc in strata[key][:each + (j < extra)]}
    return replace(plan, cases=tuple(pc for pc in plan.cases if pc.case_id in picked))


@dataclass(frozen=True)
class Work:
    """One protocol's cases, ready for every arm."""

    plan: Plan
    groups: tuple  # (model from load_model, plain model, engine cases) per design
    steps: int  # simulated steps of one pass over the cases


def prepare(plan: Plan, build_root: Path) -> Work:
    """Build (or reuse from the cache) the plan's designs and make the engine cases the sweep makes."""
    groups, steps = [], 0
    for i in sorted({pc.design_index for pc in plan.cases}):
        sd = plan.designs[i]
        built = build_one(design_params(sd.design), sd.hash, str(build_root / f"d{i:03d}-{sd.design.preset}-{sd.hash[:8]}"))
        if built.error:
            raise SystemExit(f"design {sd.label}: {built.error}")
        scene = Path(built.build_dir) / "mjcf" / "scene.xml"
        cases = [engine_case(pc, built, plan.spec) for pc in plan.cases if pc.design_index == i]
        sensed = load_model(scene, trace=False)  # what the sweep worker compiles
        groups.append((sensed, plain_model(scene), cases))
        steps += case_setups(sensed, cases[:1], plan.spec.duration_s)[0].nstep * len(cases)
    return Work(plan, tuple(groups), steps)


def raw_pass(work: Work, threads: int):
    return raw_rollout(work.groups, work.plan.spec.duration_s, threads)


def sweep_pass(work: Work, out: Path, threads: int, lanes: int):
    """One run of the study (its cases only) into ``out`` (previous results discarded)."""
    s = run_study(work.plan, out, threads=threads, lanes=lanes, resume=False, progress=False, plots=False,
                  log=lambda m: None)
    if s.n_run != len(work.plan.cases):
        raise RuntimeError(f"sweep ran {s.n_run} of {len(work.plan.cases)} cases")
    return work.steps, s.cases_wall_s


def engine_pass(work: Work, threads: int, lanes: int):
    """The same cases through run_cases alone, with the sweep's lanes and batches (no store)."""
    spec = work.plan.spec
    t0 = time.perf_counter()
    with ThreadPoolExecutor(lanes) as ex:
        for sensed, _, cases in work.groups:
            list(ex.map(lambda c: run_cases(sensed, c, sample_hz=spec.sample_hz, duration_s=spec.duration_s,
                                            nthread=threads), deal_batches(cases, spec.batch_size, lanes)))
    return work.steps, time.perf_counter() - t0


def run_protocol(name: str, work: Work, warm: Work, out: Path, args, engine: bool) -> dict:
    """Warm-up (discarded), then --repeat alternating raw / sweep (/ engine) arms; prints and returns medians."""
    nthread = max(1, args.threads // args.lanes)
    arms = {"raw": lambda w: raw_pass(w, args.threads),
            "sweep": lambda w: sweep_pass(w, out, nthread, args.lanes)}
    if engine:
        arms["engine alone"] = lambda w: engine_pass(w, nthread, args.lanes)
    t = {k: arm(lambda: f(warm), 0.0) for k, f in arms.items()}
    print(f"{name} warm-up (discarded), {len(warm.plan.cases)} cases: "
          + ", ".join(f"{k} {a.rate:,.0f} steps/s" for k, a in t.items()), flush=True)
    runs: dict[str, list] = {k: [] for k in arms}
    for r in range(args.repeat):  # alternate, so a busy neighbour on the machine hits every arm alike
        for k, f in arms.items():
            runs[k].append(arm(lambda: f(work), args.min_arm_s))
        print(f"{name} run {r}: " + ", ".join(
            f"{k} {a[-1].rate:,.0f} steps/s ({a[-1].wall_s:.1f} s, {count(len(a[-1].passes), 'pass', 'passes')})"
            for k, a in runs.items())
            + f"; ratio {runs['sweep'][-1].rate / runs['raw'][-1].rate:.3f}", flush=True)
    rates = {k: [a.rate for a in v] for k, v in runs.items()}
    ratios = [s / r for s, r in zip(rates["sweep"], rates["raw"])]
    for k, v in rates.items():
        print(f"{name} {k:12s} steps/s: {spread(v)}")
    print(f"{name} paired ratio sweep / raw: {spread(ratios, '{:.3f}')}")
    res = {"raw_steps_per_s": round(statistics.median(rates["raw"]), 1),
           "sweep_steps_per_s": round(statistics.median(rates["sweep"]), 1),
           "ratio": round(statistics.median(ratios), 3), "ratio_min": round(min(ratios), 3),
           "ratio_max": round(max(ratios), 3), "cases": len(work.plan.cases),
           "arm_s_min": round(min(a.wall_s for v in runs.values() for a in v), 2)}
    if engine:
        eng = [e / r for e, r in zip(rates["engine alone"], rates["raw"])]
        print(f"{name} paired ratio engine alone / raw: {spread(eng, '{:.3f}')}")
        res["engine_steps_per_s"] = round(statistics.median(rates["engine alone"]), 1)
        res["engine_ratio"] = round(statistics.median(eng), 3)
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=0,
                    help="holds cases (default 0: as many as a --min-arm-s arm needs, a multiple of 16)")
    ap.add_argument("--duration", type=float, default=4.0, help="holds: simulated time per case [s]")
    ap.add_argument("--threads", type=int, default=2, help="total threads of every arm")
    ap.add_argument("--lanes", type=int, default=2, help="sweep batches in flight (threads split among them)")
    ap.add_argument("--batch", type=int, default=8, help="holds: sweep batch size")
    ap.add_argument("--fig7-cases", type=int, default=256,
                    help="paper_fig7 cases: a stratified subset (default 256; 2304 = the whole protocol)")
    ap.add_argument("--fig7-study", type=Path, default=FIG7, help="the paper_fig7 study file")
    ap.add_argument("--no-fig7", action="store_true", help="skip the paper_fig7 protocol")
    add_arm_args(ap, repeat=3)
    args = ap.parse_args()
    check_arm_args(ap, args)
    for flag, v, lo in (("--cases", args.cases, 0), ("--threads", args.threads, 1), ("--lanes", args.lanes, 1),
                        ("--batch", args.batch, 1)):
        if v < lo:
            ap.error(f"{flag}={v}: valid range >= {lo}")
    if not 0.0 < args.duration <= 600.0:
        ap.error(f"--duration={args.duration}: valid range (0, 600]")
    print(load_line(), flush=True)
    out: dict = {}
    with tempfile.TemporaryDirectory(prefix="kd-sweep-bench-") as tmp:
        tmp = Path(tmp)
        plan16 = expand(parse_study(study_text(1, args.duration, args.batch), tmp / "throughput.toml"))
        warm = prepare(plan16, tmp / "builds")
        n = args.cases
        if not n:  # size the arms from a first raw pass of the warm-up cases
            steps, wall = raw_pass(warm, args.threads)
            per_case = steps / len(plan16.cases)
            n = N_COMBO * max(1, math.ceil(AUTO_MARGIN * args.min_arm_s * steps / wall / per_case / N_COMBO))
        plan = expand(parse_study(study_text(math.ceil(n / N_COMBO), args.duration, args.batch),
                                  tmp / "throughput.toml"))
        plan = replace(plan, cases=plan.cases[:n])
        print(f"holds: {n} cases (paper design, stand and crawl, slopes {list(SLOPES_DEG)} deg, mu "
              f"{list(FRICTIONS)}) x {args.duration:g} s; raw {args.threads} threads, sweep {args.lanes} lanes x "
              f"{max(1, args.threads // args.lanes)} threads, batch {args.batch}, {SAMPLE_HZ:g} Hz margins, "
              f"SQLite rows; arms >= {args.min_arm_s:g} s", flush=True)
        holds = run_protocol("holds", prepare(plan, tmp / "builds"), warm, tmp / "holds", args, engine=True)
        out.update(holds)
        if not args.no_fig7:
            full = expand(load_study(args.fig7_study))
            plan = stratified(full, args.fig7_cases)
            strata = {(pc.slope_deg, pc.design_index, pc.posture) for pc in full.cases}
            spec = plan.spec
            print(f"paper_fig7: {len(plan.cases)} of {len(full.cases)} cases ({len(strata)} slope x arm strata, "
                  f"the protocol's first robots of each) x {spec.duration_s:g} s, batch {spec.batch_size}, "
                  f"{spec.sample_hz:g} Hz margins; same threads and lanes", flush=True)
            work = prepare(plan, tmp / "builds")
            fig7 = run_protocol("paper_fig7", work, prepare(stratified(full, len(strata)), tmp / "builds"),
                                tmp / "fig7", args, engine=False)
            full_steps = work.steps / len(plan.cases) * len(full.cases)
            full_s = full_steps / fig7["sweep_steps_per_s"]
            print(f"paper_fig7: the whole protocol ({len(full.cases)} cases) would take about {full_s:.0f} s of "
                  f"case time at the median sweep rate ({full_steps / fig7['raw_steps_per_s']:.0f} s at the raw rate)")
            out.update({f"fig7_{k}": v for k, v in fig7.items()})
            out["fig7_full_case_s_estimate"] = round(full_s, 1)
    print(load_line())
    out["load_average_1min"] = round(os.getloadavg()[0], 2)
    print(json.dumps(out))


if __name__ == "__main__":
    main()

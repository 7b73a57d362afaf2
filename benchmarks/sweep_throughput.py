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
sample_hz, one SQLite row per case), by default as ``kneedesign sweep`` runs them (2 lanes x all
threads per batch; ``--config`` picks another; the engine's contact sensors computed on the sampled
steps only, records reused from batch to batch); its time is the study's case time (design builds
excluded). Rates are simulated steps per wall second; the ratio is sweep / raw of each back-to-back
pair, median over pairs; the same ratio of steps per CPU second of the process is printed beside it
(other jobs on a shared machine take wall time from an arm, hardly CPU time). After the arms, a
profile: where the sweep arm's lane-seconds went (stepping, scoring, set-up, store commits, lanes idle
at the end), the contact sensors' share of a step, and what a per-case model copy would cost.
``--closed-loop`` adds the built-in trot at 50 Hz from the stand on the holds' slopes and frictions (batch 32, as
the shipped gait study), its raw arm replaying the controls the closed loop stepped (``run_cases(controls=...)``;
the script prints how far the replay's final base positions are from the closed loop's: 0 when like for like).
``--compare-configs`` measures the alternatives (2 lanes x 1 or 2 threads, one lane or two with batch
32, 2 worker processes) against raw. The last line is JSON: ``raw_steps_per_s``,
``sweep_steps_per_s``, ``ratio`` (holds, medians), ``cpu_ratio``, the profile shares, and the same
for paper_fig7 as ``fig7_*``, with spreads.

    python benchmarks/sweep_throughput.py [--cases N] [--duration 4] [--threads 2] [--config LABEL]
        [--batch 8] [--repeat 3] [--min-arm-s 10] [--fig7-cases 256 | --no-fig7] [--compare-configs] [--closed-loop]
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import statistics
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco.rollout
import numpy as np
from benchlib import (add_arm_args, arm, check_arm_args, count, load_line, plain_model, raw_rollout,
                      rollout_setups, spread)

from kneedesign.sim.control import make_controller
from kneedesign.sim.engine import case_setups, load_model, run_cases
from kneedesign.studies.runner import DEFAULT_LANES, deal_batches, engine_case, run_study
from kneedesign.studies.spec import Plan, expand, load_study, parse_study
from kneedesign.studies.worker import build_one, design_params

SAMPLE_HZ = 50.0
SLOPES_DEG = (0, 10, 20, 30)
FRICTIONS = (0.5, 1.0)
N_COMBO = 2 * len(SLOPES_DEG) * len(FRICTIONS)
FIG7 = Path(__file__).resolve().parents[1] / "studies" / "paper_fig7.toml"
AUTO_MARGIN = 1.5
"""Auto-sized holds arms aim at this many times --min-arm-s at the warm-up's fastest rate."""
CLOSED_LOOP_BATCH = 32
"""The closed-loop sweep's batch_size, as the shipped gait study's (studies/paper_fig7_gait.toml): a gait's
numpy runs once per control period and sub-batch, so it wants many robots per call."""


def study_text(seeds: int, duration_s: float, batch: int, controller: str = "hold") -> str:
    postures = '["stand", "crawl"]' if controller == "hold" else '["stand"]'
    return f"""[study]
name = "throughput"
duration_s = {duration_s}
sample_hz = {SAMPLE_HZ}
batch_size = {batch}
[designs]
preset = "paper"
[cases]
posture = {postures}
slope_deg = {list(SLOPES_DEG)}
friction = {list(FRICTIONS)}
seeds = {seeds}
controller = ["{controller}"]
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
    scenes: tuple = ()  # each design's scene MJCF


def prepare(plan: Plan, build_root: Path) -> Work:
    """Build (or reuse from the cache) the plan's designs and make the engine cases the sweep makes."""
    groups, steps, scenes = [], 0, []
    for i in sorted({pc.design_index for pc in plan.cases}):
        sd = plan.designs[i]
        built = build_one(design_params(sd.design), sd.hash, str(build_root / f"d{i:03d}-{sd.design.preset}-{sd.hash[:8]}"))
        if built.error:
            raise SystemExit(f"design {sd.label}: {built.error}")
        scene = Path(built.build_dir) / "mjcf" / "scene.xml"
        cases = [engine_case(pc, built, plan.spec) for pc in plan.cases if pc.design_index == i]
        # what the sweep worker compiles: the engine's sensors computed on the sampled steps only
        sensed = load_model(scene, trace=False, sample_hz=plan.spec.sample_hz)
        groups.append((sensed, plain_model(scene), cases))
        scenes.append(scene)
        steps += case_setups(sensed, cases[:1], plan.spec.duration_s)[0].nstep * len(cases)
    return Work(plan, tuple(groups), steps, tuple(scenes))


def raw_pass(work: Work, threads: int):
    return raw_rollout(work.groups, work.plan.spec.duration_s, threads)


def closed_loop_controls(work: Work, threads: int) -> tuple[list, float]:
    """Per design, each case's controls as the study's closed loop steps them (``run_cases(controls=...)`` from
    the scene, compiled as for the sweep worker: sensors at the sample rate but the observed ones; the study's
    controller), and the largest
    difference between the closed loop's final base position and a raw replay of those controls [m]
    (0: the raw arm steps the very motion the sweep does)."""
    spec = work.plan.spec
    names = [next(pc.controller for pc in work.plan.cases if pc.design_index == i)
             for i in sorted({pc.design_index for pc in work.plan.cases})]  # prepare()'s group order
    out, worst = [], 0.0
    with mujoco.rollout.Rollout(nthread=threads if threads > 1 else 0) as pool:
        for name, scene, (sensed, plain, cases) in zip(names, work.scenes, work.groups):
            ctl: list = []
            res = run_cases(scene, cases, sample_hz=spec.sample_hz,
                            duration_s=spec.duration_s, nthread=threads, keep_trace=True,
                            controller=make_controller(name), controls=ctl)
            out.append(ctl)
            setups = case_setups(sensed, cases, spec.duration_s, physics=plain)
            states, _ = rollout_setups(pool, setups, threads, ctl)
            for r, traj in zip(res, states):  # full-physics rows: time, then qpos (base position first)
                k = int(np.argmin(np.abs(traj[:, 0] - r.trace.t_s[-1])))
                worst = max(worst, float(np.max(np.abs(traj[k, 1:4] - r.trace.base_pos_m[-1]))))
    return out, worst


@dataclass(frozen=True)
class Config:
    """How the sweep runs its batches: lanes (batches in flight in this process) x rollout threads per
    batch, or worker processes x threads; cases per batch (None: the study's batch_size)."""

    label: str
    lanes: int
    threads: int
    batch: int | None = None
    workers: int = 1
    default: bool = False  # kneedesign sweep's own choice of threads (run_study(threads=None)): closed loops 1 a lane


def configs(cores: int) -> dict[str, Config]:
    """The alternatives of issue 19, on ``cores`` threads in all."""
    half = max(1, cores // 2)
    return {c.label: c for c in (
        Config(f"2 lanes x {half} thread", 2, half),
        Config(default_label(cores), 2, cores, default=DEFAULT_LANES == 2 and cores == os.cpu_count()),
        Config(f"1 lane x {cores} threads, batch 32", 1, cores, 32),
        Config(f"2 lanes x {cores} threads, batch 32", 2, cores, 32),
        Config(f"2 processes x {half} thread", 2, half, workers=2))}


DEFAULT_CONFIG = "2 lanes x 2 threads (1 for closed loops)"


def default_label(cores: int) -> str:
    """The label of the configuration ``kneedesign sweep`` uses by default (runner.DEFAULT_LANES lanes x
    all cores per batch for held postures, cores / lanes for closed loops, the study's batch size)."""
    return f"{DEFAULT_LANES} lanes x {cores} threads ({max(1, cores // DEFAULT_LANES)} for closed loops)"


def sweep_pass(work: Work, out: Path, cfg: Config, profiles: list | None = None):
    """One run of the study (its cases only) into ``out`` (previous results discarded), as ``cfg``."""
    plan = work.plan
    if cfg.batch is not None:
        plan = replace(plan, spec=replace(plan.spec, batch_size=cfg.batch))
    c0 = time.process_time()
    s = run_study(plan, out, workers=cfg.workers, threads=None if cfg.default else cfg.threads, lanes=cfg.lanes,
                  resume=False,
                  progress=False, plots=False, log=lambda m: None)
    cpu = time.process_time() - c0  # of this process: worker processes' CPU is not in it
    if s.n_run != len(work.plan.cases):
        raise RuntimeError(f"sweep ran {s.n_run} of {len(work.plan.cases)} cases")
    if profiles is not None:
        profiles.append((s.cases_wall_s, s.profile))
    return work.steps, s.cases_wall_s, cpu


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def _cpu_timed(fn) -> float:
    """CPU seconds of this process spent in ``fn()`` (what other jobs on the machine change least)."""
    c0 = time.process_time()
    fn()
    return time.process_time() - c0


def print_profile(name: str, work: Work, cfg: Config, profiles: list) -> dict:
    """Where a sweep's case time went, summed over its timed passes, as shares of its lane-seconds
    (wall x lanes): stepping, scoring (Python, holding the GIL), set-up, the store's commits, lanes idle
    at the end; beside it the costs the engine no longer pays or pays once (model copies, sensor rows)."""
    wall = sum(w for w, _ in profiles)
    tot: dict = {}
    for _, p in profiles:
        for k, v in p.items():
            tot[k] = tot.get(k, 0.0) + v
    lanes = max(1, int(tot.get("lanes", 0) / max(1, len(profiles))))
    lane_s = wall * lanes
    other = lane_s - tot["batch_s"] - tot["store_s"] - tot["tail_idle_s"]
    rows = [("stepping (native, GIL released)", tot["step_s"]), ("scoring (numpy, GIL held)", tot["score_s"])]
    if tot.get("controller_s", 0.0) > 0.0:
        rows += [("controller (closed loop, Python)", tot["controller_s"]),
                 ("observation (closed loop, numpy)", tot["observe_s"])]
    rows += [("set-up (case fields, states, copies, metrics)", tot["setup_s"]),
             ("store (SQLite, 1 commit per batch)", tot["store_s"]),
            ("lanes idle at the end", tot["tail_idle_s"]), ("coordinator / waiting", other)]
    print(f"{name} profile of the sweep arm ({cfg.label}; {len(profiles)} passes, {wall:.1f} s x {lanes} lanes = "
          f"{lane_s:.1f} lane-s, {int(tot['batches'])} batches):")
    for label, v in rows:
        print(f"  {label:46s} {v:8.2f} s  {100 * v / lane_s:5.1f} %")
    if tot["step_s"] > tot["batch_s"]:
        print("  (closed loop: its step_s sums the engine's per-thread sub-batches, so stepping exceeds the lanes' "
              "time and set-up goes negative; read benchmarks/closed_loop_throughput.py for its split)")
    sensed, plain, cases = work.groups[-1]
    few = cases[:4]
    duration = work.plan.spec.duration_s
    every = load_model(work.scenes[-1], trace=False)  # the engine's sensors computed at every step
    setups = case_setups(sensed, few, duration)
    copy_s = min(_timed(lambda: copy.copy(sensed)) for _ in range(4))
    kinds = (case_setups(sensed, few, duration, physics=plain), case_setups(sensed, few, duration, physics=every), setups)
    with mujoco.rollout.Rollout(nthread=0) as pool:  # the sensors' cost: the same cases, one thread, in turn
        runs = [[_cpu_timed(lambda: rollout_setups(pool, st, 1)) for st in kinds] for _ in range(3)]
    best = [min(r[k] for r in runs) for k in range(3)]
    case_step_s = best[0] / len(few)
    rows_mb = setups[0].nstep * sensed.nsensordata * 8 / 2**20
    print(f"  the engine's contact sensors add {100 * (best[1] / best[0] - 1):.1f} % to a step computed at every "
          f"step, {100 * (best[2] / best[0] - 1):.1f} % computed on the sampled steps only, as the sweep does "
          f"(4 cases, 1 thread, CPU s, plain / every step / sampled, best of 3; their recorded rows: "
          f"{rows_mb:.1f} MB a case, {sensed.nsensordata} values x {setups[0].nstep} steps)")
    print(f"  a per-case model copy (the copy path, still used by tilt ramps, pushes, closed loops): {1e3 * copy_s:.1f} ms, "
          f"{100 * copy_s / case_step_s:.1f} % of a case's raw stepping; held cases use one mujoco.batch.Batch")
    return {"profile_" + k: round(v / lane_s, 4) for k, v in
            (("step", tot["step_s"]), ("score", tot["score_s"]), ("controller", tot.get("controller_s", 0.0)),
             ("observe", tot.get("observe_s", 0.0)), ("setup", tot["setup_s"]), ("store", tot["store_s"]),
             ("tail_idle", tot["tail_idle_s"]), ("other", other))}


def engine_pass(work: Work, threads: int, lanes: int):
    """The same cases through run_cases alone, with the sweep's lanes and batches (no store)."""
    spec = work.plan.spec
    t0 = time.perf_counter()
    with ThreadPoolExecutor(lanes) as ex:
        for sensed, _, cases in work.groups:
            list(ex.map(lambda c: run_cases(sensed, c, sample_hz=spec.sample_hz, duration_s=spec.duration_s,
                                            nthread=threads), deal_batches(cases, spec.batch_size, lanes)))
    return work.steps, time.perf_counter() - t0


def run_protocol(name: str, work: Work, warm: Work, out: Path, args, engine: bool, raw=None) -> dict:
    """Warm-up (discarded), then --repeat alternating raw / sweep (/ engine) arms; prints and returns medians.
    ``raw(work)``: the raw arm's pass (default: the holds' raw rollout)."""
    cfg = args.config
    profiles: list = []
    passes = {"raw": raw or (lambda w: raw_pass(w, args.threads)),
              "sweep": lambda w, p=None: sweep_pass(w, out, cfg, p)}
    if engine:
        passes["engine alone"] = lambda w: engine_pass(w, cfg.threads, cfg.lanes)
    arms = dict(passes)
    arms["sweep"] = lambda w: passes["sweep"](w, profiles if w is work else None)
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
    cpu_ratios = [s.cpu_rate / r.cpu_rate for s, r in zip(runs["sweep"], runs["raw"])]
    for k, v in rates.items():
        print(f"{name} {k:12s} steps/s: {spread(v)}")
    print(f"{name} paired ratio sweep / raw: {spread(ratios, '{:.3f}')}")
    print(f"{name} paired ratio of steps per CPU second (this process's CPU; other jobs change it least), "
          f"sweep / raw: {spread(cpu_ratios, '{:.3f}')}")
    res = {"raw_steps_per_s": round(statistics.median(rates["raw"]), 1),
           "sweep_steps_per_s": round(statistics.median(rates["sweep"]), 1),
           "ratio": round(statistics.median(ratios), 3), "ratio_min": round(min(ratios), 3),
           "ratio_max": round(max(ratios), 3), "cpu_ratio": round(statistics.median(cpu_ratios), 3),
           "cases": len(work.plan.cases),
           "arm_s_min": round(min(a.wall_s for v in runs.values() for a in v), 2)}
    if engine:
        eng = [e / r for e, r in zip(rates["engine alone"], rates["raw"])]
        print(f"{name} paired ratio engine alone / raw: {spread(eng, '{:.3f}')}")
        res["engine_steps_per_s"] = round(statistics.median(rates["engine alone"]), 1)
        res["engine_ratio"] = round(statistics.median(eng), 3)
    res.update(print_profile(name, work, cfg, profiles))
    return res


def compare_configs(work: Work, warm: Work, out: Path, args) -> dict:
    """Each alternative of :func:`configs` against raw in back-to-back arms (after a discarded warm-up
    of each), --repeat rounds in turn; prints the paired ratios and returns their medians by label."""
    alts = configs(args.threads)
    for cfg in alts.values():
        arm(lambda: sweep_pass(warm, out, cfg), 0.0)
    ratios: dict[str, list] = {k: [] for k in alts}
    for r in range(args.repeat):
        for label, cfg in alts.items():
            raw = arm(lambda: raw_pass(work, args.threads), args.min_arm_s)
            sw = arm(lambda: sweep_pass(work, out, cfg), args.min_arm_s)
            ratios[label].append(sw.rate / raw.rate)
            cpu = "" if cfg.workers > 1 else f"; per CPU second {sw.cpu_rate / raw.cpu_rate:.3f}"
            print(f"configs run {r}: {label:32s} sweep {sw.rate:,.0f} / raw {raw.rate:,.0f} steps/s = "
                  f"{ratios[label][-1]:.3f}{cpu}", flush=True)
    for label, v in ratios.items():
        print(f"configs {label:32s} paired ratio: {spread(v, '{:.3f}')}")
    return {label: round(statistics.median(v), 3) for label, v in ratios.items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=0,
                    help="holds cases (default 0: as many as a --min-arm-s arm needs, a multiple of 16)")
    ap.add_argument("--duration", type=float, default=4.0, help="holds: simulated time per case [s]")
    ap.add_argument("--threads", type=int, default=2, help="total threads of every arm")
    ap.add_argument("--config", default=None,
                    help="how the sweep arm runs its batches: one of the --compare-configs labels "
                         f"(default: the sweep's own default, '{DEFAULT_CONFIG}' on 2 threads)")
    ap.add_argument("--compare-configs", action="store_true",
                    help="also measure every alternative (lanes x threads, one pool with batch 32, worker "
                         "processes) against raw on the holds cases")
    ap.add_argument("--batch", type=int, default=8, help="holds: sweep batch size")
    ap.add_argument("--closed-loop", action="store_true",
                    help="also a closed-loop sweep (the built-in trot at 50 Hz) against raw rollout replaying "
                         "its controls")
    ap.add_argument("--fig7-cases", type=int, default=256,
                    help="paper_fig7 cases: a stratified subset (default 256; 2304 = the whole protocol)")
    ap.add_argument("--fig7-study", type=Path, default=FIG7, help="the paper_fig7 study file")
    ap.add_argument("--no-fig7", action="store_true", help="skip the paper_fig7 protocol")
    add_arm_args(ap, repeat=3)
    args = ap.parse_args()
    check_arm_args(ap, args)
    for flag, v, lo in (("--cases", args.cases, 0), ("--threads", args.threads, 1), ("--batch", args.batch, 1)):
        if v < lo:
            ap.error(f"{flag}={v}: valid range >= {lo}")
    alts = configs(args.threads)
    label = args.config or default_label(args.threads)
    if label not in alts:
        ap.error(f"--config={label!r}: valid: {', '.join(repr(k) for k in alts)}")
    args.config = alts[label]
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
            steps, wall, _ = raw_pass(warm, args.threads)
            per_case = steps / len(plan16.cases)
            n = N_COMBO * max(1, math.ceil(AUTO_MARGIN * args.min_arm_s * steps / wall / per_case / N_COMBO))
        plan = expand(parse_study(study_text(math.ceil(n / N_COMBO), args.duration, args.batch),
                                  tmp / "throughput.toml"))
        plan = replace(plan, cases=plan.cases[:n])
        print(f"holds: {n} cases (paper design, stand and crawl, slopes {list(SLOPES_DEG)} deg, mu "
              f"{list(FRICTIONS)}) x {args.duration:g} s; raw {args.threads} threads, sweep {args.config.label}, "
              f"batch {args.config.batch or args.batch}, {SAMPLE_HZ:g} Hz margins, SQLite rows; arms >= "
              f"{args.min_arm_s:g} s", flush=True)
        work = prepare(plan, tmp / "builds")
        holds = run_protocol("holds", work, warm, tmp / "holds", args, engine=True)
        out.update(holds)
        if args.compare_configs:
            out["configs"] = compare_configs(work, warm, tmp / "holds", args)
        if args.closed_loop:
            seeds = max(1, math.ceil(n / (N_COMBO // 2)))
            cl = expand(parse_study(study_text(seeds, args.duration, CLOSED_LOOP_BATCH, "trot"), tmp / "trot.toml"))
            cl_warm = expand(parse_study(study_text(1, args.duration, CLOSED_LOOP_BATCH, "trot"), tmp / "trot.toml"))
            cl_work, cl_warm_work = prepare(cl, tmp / "builds"), prepare(cl_warm, tmp / "builds")
            replay, worst = {}, 0.0
            for w in (cl_warm_work, cl_work):
                replay[id(w)], off = closed_loop_controls(w, args.threads)
                worst = max(worst, off)
            print(f"closed loop: {len(cl.cases)} cases, the built-in trot at 50 Hz from the stand, same slopes and "
                  f"frictions, batch {CLOSED_LOOP_BATCH}; raw: the same case models replaying the closed loop's "
                  f"controls open loop (final base positions agree to {worst:.1e} m), like for like", flush=True)
            res = run_protocol("closed loop", cl_work, cl_warm_work, tmp / "trot", args, engine=False,
                               raw=lambda w: raw_rollout(w.groups, w.plan.spec.duration_s, args.threads,
                                                         replay[id(w)]))
            out.update({f"closed_loop_{k}": v for k, v in res.items()})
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

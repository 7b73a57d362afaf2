"""Scenario-engine throughput, and what its contact sensors and scoring cost (issues 5 and 6).

Run: ``python benchmarks/sim_throughput.py [--build DIR] [--cases 8] [--duration 2] [--sample-hz 50]
[--repeat 3] [--min-arm-s 10]``.

Prints, for crawl cases on a 20 deg slope:
1. rollout speed (physics steps/s) on 1 and 2 threads of the MJCF's own models;
2. the same rollout of the engine's models (``load_model`` adds passive contact sensors that rollout
   records at every step): the sensors' share of the rollout, paired run by run;
3. the cost of scoring the recorded rows at ``sample_hz`` (contacts, margins, metrics) per case;
4. the memory each case records.
Every figure comes from arms of at least ``--min-arm-s`` wall seconds (the cases are stepped or scored
again until then), after a discarded warm-up of each; plain and sensed arms alternate ``--repeat``
times and the spread (min / median / max, every run) is printed. The inputs are the engine's own
(`kneedesign.sim.engine.case_setups`, `score_rollouts`); the rollout is raw `mujoco.rollout`.
"""

from __future__ import annotations

import argparse
import math
import statistics
import tempfile
import time
from pathlib import Path

import mujoco.rollout
from benchlib import add_arm_args, arm, check_arm_args, load_line, plain_model, rollout_setups, spread

from kneedesign.build import build_design
from kneedesign.params import load_design
from kneedesign.sim.engine import Case, case_setups, load_model, score_rollouts
from kneedesign.sim.postures import load_postures


def _build_dir(arg: str | None, tmp: Path) -> Path:
    if arg:
        return Path(arg)
    return build_design(load_design("paper"), out_dir=tmp / "paper", progress=False, render=False).out_dir


def _roll(setups, nthread: int, keep: bool = False):
    """(steps, wall s) of one rollout call over ``setups`` (the pool's start-up is not timed)."""
    with mujoco.rollout.Rollout(nthread=nthread if nthread > 1 else 0) as pool:
        t0 = time.perf_counter()
        rec = rollout_setups(pool, setups, nthread)
        wall = time.perf_counter() - t0
    steps = setups[0].nstep * len(setups)
    return (steps, wall, rec) if keep else (steps, wall)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", help="existing build folder (default: build the paper preset in a temp dir)")
    ap.add_argument("--cases", type=int, default=8)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--sample-hz", type=float, default=50.0)
    add_arm_args(ap, repeat=3)
    args = ap.parse_args()
    check_arm_args(ap, args)
    if args.cases < 1 or not 0.0 < args.duration <= 600.0 or not 0.0 < args.sample_hz <= 10_000.0:
        ap.error("valid ranges: --cases >= 1, --duration (0, 600], --sample-hz (0, 10000]")
    print(load_line(), flush=True)

    with tempfile.TemporaryDirectory(prefix="kd-sim-bench-") as tmp:
        out = _build_dir(args.build, Path(tmp))
        scene = out / "mjcf" / "scene.xml"
        sensed = load_model(scene, trace=False)  # what the sweep worker compiles
        physics = plain_model(scene)
        postures = load_postures(out, sensed)
    cases = [Case(name=f"c{i}", posture=postures["crawl"], slope_rad=math.radians(20.0), friction=0.6 + 0.05 * i,
                  hold_kp_nm_rad=2000.0) for i in range(args.cases)]
    plain = case_setups(sensed, cases, args.duration, physics=physics)
    with_sensors = case_setups(sensed, cases, args.duration)
    dt = sensed.opt.timestep
    nstep = plain[0].nstep
    stride = max(1, int(round(1.0 / (args.sample_hz * dt))))
    print(f"{args.cases} crawl cases x {args.duration:g} s ({nstep} steps of {dt * 1e3:g} ms), sampling at "
          f"{args.sample_hz:g} Hz (every {stride} steps); arms >= {args.min_arm_s:g} s", flush=True)

    for nthread in (1, 2):  # warm-up, discarded
        _roll(plain, nthread), _roll(with_sensors, nthread)
    plain1 = []
    for nthread in (1, 2):
        rates = {"plain": [], "sensed": []}
        for r in range(args.repeat):  # alternate, so a busy neighbour hits both alike
            for key, setups in (("plain", plain), ("sensed", with_sensors)):
                a = arm(lambda: _roll(setups, nthread), args.min_arm_s)
                rates[key].append(a.rate)
            print(f"rollout, {nthread} thread(s), run {r}: MJCF's own models {rates['plain'][-1]:,.0f} steps/s, "
                  f"with the engine's contact sensors {rates['sensed'][-1]:,.0f} steps/s", flush=True)
        share = [(p / s - 1) * 100 for p, s in zip(rates["plain"], rates["sensed"])]
        print(f"rollout, {nthread} thread(s): MJCF's own models {spread(rates['plain'])} steps/s")
        print(f"rollout, {nthread} thread(s): engine's models {spread(rates['sensed'])} steps/s")
        print(f"rollout, {nthread} thread(s): sensors' cost, paired: {spread(share, '{:+.1f}', ' %')}", flush=True)
        plain1 = rates["plain"] if nthread == 1 else plain1

    _, _, (states, sensordata) = _roll(with_sensors, 2, keep=True)
    results = score_rollouts(with_sensors, cases, states, sensordata, args.sample_hz)  # warm-up, discarded
    per_case = []
    for _ in range(args.repeat):
        a = arm(lambda: (len(cases), _timed(lambda: score_rollouts(with_sensors, cases, states, sensordata,
                                                                   args.sample_hz))), args.min_arm_s)
        per_case.append(a.wall_s / a.work)
    rollout_case_s = nstep / statistics.median(plain1)  # one case's plain rollout on one thread
    print(f"scoring the recorded rows: {spread([s * 1e3 for s in per_case], '{:.2f}', ' ms/case')} = "
          f"{statistics.median(per_case) / rollout_case_s * 100:.1f} % of the plain rollout's CPU time "
          f"(1 thread, median); statuses {sorted({r.status for r in results})}")
    mb = 8 * nstep / 1e6
    print(f"recorded per case: states {states.shape[-1] * mb:.1f} MB, sensor rows {sensed.nsensordata} values/step "
          f"= {sensed.nsensordata * mb:.1f} MB")
    print(load_line())


def _timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()

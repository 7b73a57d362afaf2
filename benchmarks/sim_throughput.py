"""Scenario-engine throughput, and what its contact sensors and scoring cost (issues 5 and 6).

Run: ``python benchmarks/sim_throughput.py [--build DIR] [--cases 8] [--duration 2] [--sample-hz 50]``.

Prints, for crawl cases on a 20 deg slope:
1. rollout speed (physics steps/s) on 1 and 2 threads of the MJCF's own models;
2. the same rollout of the engine's models (``load_model`` adds passive contact sensors that rollout
   records at every step): the sensors' share of the rollout;
3. the cost of scoring the recorded rows at ``sample_hz`` (contacts, margins, metrics) per case;
4. the memory each case records.
Wall times: on a shared machine run it twice and read the lower figures.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

from kneedesign.sim import engine
from kneedesign.sim.engine import Case, load_model
from kneedesign.sim.postures import load_postures


def _build_dir(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    from kneedesign.build import build_design
    from kneedesign.params import load_design

    out = Path(tempfile.mkdtemp(prefix="kd_bench_")) / "paper"
    return build_design(load_design("paper"), out_dir=out, progress=False, render=False).out_dir


def _prepare(base: mujoco.MjModel, info, cases, nstep: int, dt: float):
    t_step = dt * np.arange(1, nstep + 1)
    group = []
    for i, c in enumerate(cases):
        m = engine._case_model(base, info, c, no_creep=True)
        s0, ctrl = engine._initial_state(m, info, c)
        group.append((i, m, s0, ctrl, engine._xfrc_schedule(m, info, c, t_step - dt)))
    return group


def _best_rollout(group, nstep: int, nthread: int, repeat: int = 2):
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = engine._rollout(group, nstep, nthread)
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", help="existing build folder (default: build the paper preset in a temp dir)")
    ap.add_argument("--cases", type=int, default=8)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--sample-hz", type=float, default=50.0)
    args = ap.parse_args()

    out = _build_dir(args.build)
    scene = out / "mjcf" / "scene.xml"
    sensed = load_model(scene, trace=False)  # what the sweep worker compiles
    plain = mujoco.MjModel.from_xml_path(str(scene))
    info = engine._model_info(sensed)
    postures = load_postures(out, sensed)
    cases = [Case(name=f"c{i}", posture=postures["crawl"], slope_rad=math.radians(20.0), friction=0.6 + 0.05 * i,
                  hold_kp_nm_rad=2000.0) for i in range(args.cases)]
    dt = sensed.opt.timestep
    nstep = int(round(args.duration / dt))
    stride = max(1, int(round(1.0 / (args.sample_hz * dt))))
    total_steps = args.cases * nstep
    print(f"{args.cases} crawl cases x {args.duration:g} s ({nstep} steps of {dt * 1e3:g} ms), sampling at "
          f"{args.sample_hz:g} Hz (every {stride} steps)")

    plain_group = _prepare(plain, info, cases, nstep, dt)
    sensed_group = _prepare(sensed, info, cases, nstep, dt)
    t_plain1 = math.nan
    for nthread in (1, 2):
        t_plain, _ = _best_rollout(plain_group, nstep, nthread)
        t_plain1 = t_plain if nthread == 1 else t_plain1
        t_sensed, (states, sensordata) = _best_rollout(sensed_group, nstep + 1, nthread)
        print(f"rollout, {nthread} thread(s): MJCF's own models {total_steps / t_plain:,.0f} steps/s, with the "
              f"engine's contact sensors {total_steps / t_sensed:,.0f} steps/s ({(t_sensed / t_plain - 1) * 100:+.1f} %)")
    t0 = time.perf_counter()
    results = [engine._score(m, info, cases[i], traj[:nstep], sens, stride, keep_trace=False)
               for (i, m, _, _, _), traj, sens in zip(sensed_group, states, sensordata)]
    t_score = time.perf_counter() - t0
    print(f"scoring the recorded rows: {t_score / args.cases * 1e3:.1f} ms/case = "
          f"{t_score / t_plain1 * 100:.1f} % of the plain rollout's CPU time; "
          f"statuses {sorted({r.status for r in results})}")
    mb = 8 * (nstep + 1) / 1e6
    print(f"recorded per case: states {states.shape[-1] * mb:.1f} MB, sensor rows {sensed.nsensordata} values/step "
          f"= {sensed.nsensordata * mb:.1f} MB")


if __name__ == "__main__":
    main()

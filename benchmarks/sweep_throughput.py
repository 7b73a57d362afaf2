"""Sweep engine throughput against raw mujoco.rollout on the same batch of models, in one process.

Raw: the per-case models and initial states the engine builds (rotated gravity, friction, elliptic
no-creep cones, posture held by constant position targets), stepped by one `mujoco.rollout.Rollout`
call with THREADS threads. Sweep: the same cases as a study run by `kneedesign.studies.runner.run_study`
(contacts and margins sampled at SAMPLE_HZ, one SQLite row committed per case) with the same total
number of threads. For reference it also times `run_cases` alone with the same lanes and batches
(the engine's scoring without the study layer). Simulated steps per wall-clock second of each; the last line is JSON.

    python benchmarks/sweep_throughput.py [--cases 16] [--duration 4] [--threads 2] [--lanes 2]
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import mujoco
import mujoco.rollout
import numpy as np

from kneedesign.build import build_design
from kneedesign.params import load_design
from kneedesign.sim import engine
from kneedesign.studies.runner import _deal, run_study
from kneedesign.studies.spec import parse_study
from kneedesign.studies.worker import _postures

SAMPLE_HZ = 50.0
SLOPES_DEG = (0, 10, 20, 30)
FRICTIONS = (0.5, 1.0)


def study_text(n_cases: int, duration_s: float, batch: int) -> str:
    n_combo = 2 * len(SLOPES_DEG) * len(FRICTIONS)
    seeds = max(1, math.ceil(n_cases / n_combo))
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


def raw_rollout(scene: Path, build_dir: Path, plan_cases, duration_s: float, nthread: int) -> tuple[float, int]:
    """Wall time [s] and total steps of the raw rollout of the engine's per-case models.

    The models are the MJCF's own, without the contact sensors the engine adds for its scoring."""
    base = mujoco.MjModel.from_xml_path(str(scene))
    info = engine._model_info(engine.load_model(scene))
    postures = _postures(build_dir, base)
    models, states, ctrls = [], [], []
    for pc in plan_cases:
        case = engine.Case(slope_rad=math.radians(pc.slope_deg), heading_rad=math.radians(pc.heading_deg),
                           friction=pc.friction, posture=postures[pc.posture])
        m = engine._case_model(base, info, case, True)
        s0, ctrl = engine._initial_state(m, info, case)
        models.append(m), states.append(s0), ctrls.append(ctrl)
    nstep = int(round(duration_s / base.opt.timestep))
    control = np.stack([c[None, :] for c in ctrls])
    datas = [mujoco.MjData(base) for _ in range(nthread)]
    t0 = time.perf_counter()
    with mujoco.rollout.Rollout(nthread=nthread if nthread > 1 else 0) as pool:
        pool.rollout(models, datas, np.stack(states), control, control_spec=int(mujoco.mjtState.mjSTATE_CTRL),
                     nstep=nstep, initial_warmstart=np.zeros((len(models), base.nv)))
    return time.perf_counter() - t0, nstep * len(models)


def engine_only(scene: Path, build_dir: Path, plan_cases, duration_s: float, lanes: int, nthread: int,
                batch: int) -> float:
    """Wall time [s] of the same cases through run_cases alone (same lanes and batches, no store)."""
    from concurrent.futures import ThreadPoolExecutor

    base = engine.load_model(scene, trace=False)  # what the sweep worker compiles
    postures = _postures(build_dir, base)
    cases = [engine.Case(slope_rad=math.radians(pc.slope_deg), heading_rad=math.radians(pc.heading_deg),
                         friction=pc.friction, posture=postures[pc.posture]) for pc in plan_cases]
    chunks = _deal(cases, batch, lanes)  # the sweep's batching
    t0 = time.perf_counter()
    with ThreadPoolExecutor(lanes) as ex:
        list(ex.map(lambda c: engine.run_cases(base, c, sample_hz=SAMPLE_HZ, duration_s=duration_s, nthread=nthread),
                    chunks))
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=16)
    ap.add_argument("--duration", type=float, default=4.0, help="simulated time per case [s]")
    ap.add_argument("--threads", type=int, default=2, help="total threads of both runs")
    ap.add_argument("--lanes", type=int, default=2, help="sweep batches in flight (threads split among them)")
    ap.add_argument("--batch", type=int, default=8, help="sweep batch size")
    ap.add_argument("--repeat", type=int, default=5,
                    help="alternate raw and sweep this often; medians of the rates and of the paired ratios")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        b = build_design(load_design("paper"), tmp / "build", progress=False, render=False)
        spec = parse_study(study_text(args.cases, args.duration, args.batch), tmp / "throughput.toml")
        from kneedesign.studies.spec import expand

        cases = expand(spec).cases[: args.cases]
        nthread = max(1, args.threads // args.lanes)
        raw, sweep, eng = [], [], []
        for k in range(args.repeat):  # alternate, so a busy neighbour on the machine hits both alike
            raw_s, steps = raw_rollout(b.out_dir / "mjcf" / "scene.xml", b.out_dir, cases, args.duration, args.threads)
            raw.append(steps / raw_s)
            s = run_study(spec, tmp / f"out{k}", threads=nthread, lanes=args.lanes, progress=False, plots=False,
                          log=lambda m: None)
            assert s.n_run >= len(cases) and s.n_failed == 0
            sweep.append(steps * s.n_run / len(cases) / s.cases_wall_s)
            eng.append(steps / engine_only(b.out_dir / "mjcf" / "scene.xml", b.out_dir, cases, args.duration,
                                           args.lanes, nthread, args.batch))
            print(f"run {k}: raw {raw[-1]:,.0f} steps/s, sweep {sweep[-1]:,.0f} steps/s, "
                  f"engine alone {eng[-1]:,.0f} steps/s")
        raw_rate, sweep_rate = float(np.median(raw)), float(np.median(sweep))
        ratio = float(np.median(np.array(sweep) / np.array(raw)))  # paired: each sweep against its raw neighbour
        print(f"raw rollout: {len(cases)} cases x {args.duration:g} s, {args.threads} threads: {raw_rate:,.0f} steps/s")
        print(f"sweep: {args.lanes} lanes x {nthread} threads, batch {args.batch}, {SAMPLE_HZ:g} Hz margins, "
              f"SQLite rows: {sweep_rate:,.0f} steps/s")
        print(f"engine alone (run_cases, same lanes and batches, no store): {float(np.median(eng)):,.0f} steps/s, "
              f"paired ratio to raw {float(np.median(np.array(eng) / np.array(raw))):.3f}")
        print(json.dumps({"raw_steps_per_s": round(raw_rate, 1), "sweep_steps_per_s": round(sweep_rate, 1),
                          "ratio": round(ratio, 3)}))


if __name__ == "__main__":
    main()

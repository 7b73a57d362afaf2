"""Scenario-engine throughput, and the contact-extraction choice measured (issue 5).

Run: ``python benchmarks/sim_throughput.py [--build DIR] [--cases 8] [--duration 2] [--sample-hz 100]``.

Prints, for crawl cases on a 20 deg slope:
1. rollout speed (physics steps/s) on 1 and 2 threads;
2. cost of scoring from recorded states (mj_forward at sample_hz + contacts + margins) per case;
3. the alternative: the same rollout with MuJoCo contact sensors (foot, knee and base subtrees vs
   the floor, num=8 each) evaluated at every step, i.e. what reading contacts from sensordata costs,
   and the memory each approach records per case.
Wall times: on a shared machine run it twice and read the lower figures.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from kneedesign.sim import engine
from kneedesign.sim.contacts import LEGS
from kneedesign.sim.engine import Case, load_model
from kneedesign.sim.postures import load_postures


def _build_dir(arg: str | None) -> Path:
    if arg:
        return Path(arg)
    from kneedesign.build import build_design
    from kneedesign.params import load_design

    out = Path(tempfile.mkdtemp(prefix="kd_bench_")) / "paper"
    return build_design(load_design("paper"), out_dir=out, progress=False, render=False).out_dir


def _with_contact_sensors(scene: Path) -> Path:
    """A copy of scene.xml beside it with contact sensors on every foot, knee and the base subtree."""
    sensors = []
    for leg in LEGS:
        for body in (f"{leg}_FOOT", f"{leg}_KNEE_WHEEL"):
            sensors.append(f'<contact name="{body}_c" body1="{body}" geom2="floor" num="8" '
                           f'data="found force pos normal tangent" reduce="maxforce"/>')
    sensors.append('<contact name="base_c" subtree1="base" geom2="floor" num="8" data="found force" reduce="netforce"/>')
    text = scene.read_text().replace("</mujoco>", "<sensor>" + "".join(sensors) + "</sensor>\n</mujoco>")
    out = scene.with_name("scene_contact_sensors.xml")
    out.write_text(text)
    return out


def _prepare(scene: Path, cases, nstep: int, dt: float):
    base = load_model(scene)
    info = engine._model_info(base)
    t_step = dt * np.arange(1, nstep + 1)
    group = []
    for i, c in enumerate(cases):
        m = engine._case_model(base, info, c, no_creep=True)
        s0, ctrl = engine._initial_state(m, info, c)
        group.append((i, m, s0, ctrl, engine._xfrc_schedule(m, info, c, t_step - dt)))
    return info, group


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", help="existing build folder (default: build the paper preset in a temp dir)")
    ap.add_argument("--cases", type=int, default=8)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--sample-hz", type=float, default=100.0)
    args = ap.parse_args()

    out = _build_dir(args.build)
    scene = out / "mjcf" / "scene.xml"
    postures = load_postures(out, load_model(scene))
    cases = [Case(name=f"c{i}", posture=postures["crawl"], slope_rad=math.radians(20.0), friction=0.6 + 0.05 * i,
                  hold_kp_nm_rad=2000.0) for i in range(args.cases)]
    dt = load_model(scene).opt.timestep
    nstep = int(round(args.duration / dt))
    stride = max(1, int(round(1.0 / (args.sample_hz * dt))))
    total_steps = args.cases * nstep
    print(f"{args.cases} crawl cases x {args.duration:g} s ({nstep} steps of {dt * 1e3:g} ms), sampling at "
          f"{args.sample_hz:g} Hz (every {stride} steps)")

    info, group = _prepare(scene, cases, nstep, dt)
    for nthread in (1, 2):
        t0 = time.perf_counter()
        states = engine._rollout(group, nstep, nthread)
        dt_roll = time.perf_counter() - t0
        print(f"rollout, {nthread} thread(s): {dt_roll:.2f} s -> {total_steps / dt_roll:,.0f} steps/s")

    t0 = time.perf_counter()
    results = [engine._score(m, info, cases[i], traj, ctrl, xfrc, stride, keep_trace=False)
               for (i, m, _, ctrl, xfrc), traj in zip(group, states)]
    dt_score = time.perf_counter() - t0
    n_samples = args.cases * len(range(stride - 1, nstep, stride))
    print(f"scoring from recorded states (mj_forward + contacts + margins): {dt_score:.2f} s for {n_samples} samples "
          f"-> {dt_score / n_samples * 1e6:.0f} us/sample, {dt_score / args.cases * 1e3:.0f} ms/case; "
          f"statuses {sorted({r.status for r in results})}")

    sensor_scene = _with_contact_sensors(scene)
    try:
        _, sgroup = _prepare(sensor_scene, cases, nstep, dt)
        nsens, nstate = sgroup[0][1].nsensordata, len(group[0][2])
        t0 = time.perf_counter()
        engine._rollout(sgroup, nstep, 1)
        dt_sens = time.perf_counter() - t0
    finally:
        sensor_scene.unlink()
    t0 = time.perf_counter()
    engine._rollout(group, nstep, 1)
    dt_plain = time.perf_counter() - t0
    print(f"contact sensors every step, 1 thread: {dt_sens:.2f} s vs {dt_plain:.2f} s without "
          f"(+{(dt_sens - dt_plain) / args.cases * 1e3:.0f} ms/case, {(dt_sens / dt_plain - 1) * 100:+.0f} %) "
          f"vs +{dt_score / args.cases * 1e3:.0f} ms/case for mj_forward at {args.sample_hz:g} Hz")
    mb = 8 * nstep / 1e6
    print(f"recorded per case: states {nstate * mb:.1f} MB; contact sensordata {nsens} values/step = {nsens * mb:.1f} MB "
          f"(rollout records sensors at every step)")


if __name__ == "__main__":
    main()

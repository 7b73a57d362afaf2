"""The benchmarks' shared timing rule and raw-rollout baseline.

Rule: every timed arm lasts at least ``MIN_ARM_S`` of wall time (its unit of work is repeated until
then), a warm-up is run first and discarded, and the spread over runs (min / median / max and every
value) is printed beside the machine's load average, because on a shared machine other jobs lower
every figure (paired ratios of arms run back to back suffer least).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

MIN_ARM_S = 10.0
"""Shortest wall time of a timed arm [s]: arms of ~1 s gave paired ratios of 0.74 and 0.91 on an idle machine."""


@dataclass(frozen=True)
class Pass:
    """One run of an arm's unit of work: units done (steps, sets, builds), wall and CPU seconds."""

    work: float
    wall_s: float
    cpu_s: float


@dataclass(frozen=True)
class Arm:
    passes: tuple[Pass, ...]

    @property
    def work(self) -> float:
        return sum(p.work for p in self.passes)

    @property
    def wall_s(self) -> float:
        return sum(p.wall_s for p in self.passes)

    @property
    def cpu_s(self) -> float:
        return sum(p.cpu_s for p in self.passes)

    @property
    def rate(self) -> float:
        """Work per wall second over the whole arm."""
        return self.work / self.wall_s

    @property
    def cpu_rate(self) -> float:
        """Work per CPU second of this process over the whole arm (what other jobs on the machine change
        least: they take wall time from an arm, not CPU time)."""
        return self.work / max(1e-12, self.cpu_s)

    def walls(self) -> list[float]:
        return [p.wall_s for p in self.passes]

    def cpus(self) -> list[float]:
        return [p.cpu_s for p in self.passes]


def arm(run: Callable[[], object], min_s: float = MIN_ARM_S, min_passes: int = 1) -> Arm:
    """Repeat ``run()`` until its passes add up to ``min_s`` wall seconds and at least ``min_passes``.

    ``run()`` returns the work it did, or ``(work, wall_s)`` / ``(work, wall_s, cpu_s)`` when it times
    the relevant part itself (e.g. a sweep's case time without its builds); otherwise the call is
    timed here (wall, and CPU of this process's threads).
    """
    passes: list[Pass] = []
    while len(passes) < min_passes or sum(p.wall_s for p in passes) < min_s:
        w0, c0 = time.perf_counter(), time.process_time()
        out = run()
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        if isinstance(out, tuple):
            work, wall, *rest = out
            cpu = rest[0] if rest else cpu
        else:
            work = out
        if wall <= 0.0:
            raise RuntimeError("benchmark pass took no time: nothing to measure")
        passes.append(Pass(float(work), float(wall), float(cpu)))
    return Arm(tuple(passes))


def spread(values: Sequence[float], fmt: str = "{:,.0f}", unit: str = "") -> str:
    """'min A / median B / max C unit (n runs: v1, v2, ...)'."""
    f = lambda v: fmt.format(v)  # noqa: E731
    vals = list(values)
    return (f"min {f(min(vals))} / median {f(statistics.median(vals))} / max {f(max(vals))}{unit} "
            f"({count(len(vals), 'run')}: {', '.join(f(v) for v in vals)})")


def count(n: int, word: str, plural: str | None = None) -> str:
    """'1 pass', '3 passes'."""
    return f"{n} {word if n == 1 else plural or word + 's'}"


def load_line() -> str:
    """The machine's cores and load average (as `uptime` prints it), with the caveat."""
    one, five, fifteen = os.getloadavg()
    return (f"machine: {os.cpu_count()} cores, load average {one:.2f}, {five:.2f}, {fifteen:.2f} (1, 5, 15 min); "
            f"a shared machine's other jobs lower every wall-clock figure")


def add_arm_args(ap: argparse.ArgumentParser, repeat: int | None = None) -> None:
    """--min-arm-s (and --repeat: timed runs of each arm, alternated, after the warm-up)."""
    ap.add_argument("--min-arm-s", type=float, default=MIN_ARM_S,
                    help=f"shortest wall time of each timed arm [s] (default {MIN_ARM_S:g})")
    if repeat is not None:
        ap.add_argument("--repeat", type=int, default=repeat,
                        help=f"timed runs of each arm after the discarded warm-up (default {repeat})")


def check_arm_args(ap: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    if not args.min_arm_s > 0.0:
        ap.error(f"--min-arm-s={args.min_arm_s}: valid range > 0")
    if getattr(args, "repeat", 1) < 1:
        ap.error(f"--repeat={args.repeat}: valid range >= 1")


# ------------------------------------------------------------------------------- raw rollout
RAW_CHUNK_CASES = 32
"""Cases per rollout call of the raw baseline (as the engine's MAX_BATCH_CASES: bounds the memory of the
records and of the per-case model copies, 3.4 MB each for the paper design)."""


def plain_model(scene):
    """The MJCF's own model (its physics and sensors, without the engine's contact sensors), textures
    dropped as the engine drops them (they are most of a model copy and never enter the physics)."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(scene))
    for mat in spec.materials:
        mat.textures = [""] * len(mat.textures)
    for tex in list(spec.textures):
        spec.delete(tex)
    return spec.compile()


def rollout_setups(pool, setups, nthread: int, controls=None):
    """One ``mujoco.rollout`` call over holds (:func:`kneedesign.sim.engine.case_setups` of one design),
    recording every state and sensor row as the engine does, or replaying ``controls`` (one (nstep, nu)
    array per setup: what ``run_cases(controls=...)`` recorded of a closed loop). Returns (states, sensordata)."""
    import mujoco

    if any(s.xfrc is not None for s in setups):
        raise ValueError("the raw baseline steps holds only (no tilt ramp, no push)")
    datas = [mujoco.MjData(setups[0].model) for _ in range(max(1, min(nthread, len(setups))))]
    ctrl = (np.stack([s.ctrl[None, :] for s in setups]) if controls is None
            else np.ascontiguousarray(np.stack(controls)))
    return pool.rollout([s.model for s in setups], datas, np.stack([s.state for s in setups]),
                        ctrl, control_spec=int(mujoco.mjtState.mjSTATE_CTRL),
                        nstep=setups[0].nstep, initial_warmstart=np.zeros((len(setups), setups[0].model.nv)))


def raw_rollout(groups, duration_s: float, nthread: int, controls=None) -> tuple[int, float, float]:
    """(steps, wall seconds, CPU seconds of this process) of the raw rollout of ``groups``: (model from
    load_model, plain model, engine cases) per design, holding the postures or replaying ``controls`` (per
    group, one (nstep, nu) array per case). Cases are set up in chunks of RAW_CHUNK_CASES outside the timed
    calls."""
    import mujoco.rollout

    from kneedesign.sim.engine import case_setups

    steps, wall, cpu = 0, 0.0, 0.0
    with mujoco.rollout.Rollout(nthread=nthread if nthread > 1 else 0) as pool:
        for g, (sensed, plain, cases) in enumerate(groups):
            for i in range(0, len(cases), RAW_CHUNK_CASES):
                setups = case_setups(sensed, cases[i:i + RAW_CHUNK_CASES], duration_s, physics=plain)
                ctl = None if controls is None else controls[g][i:i + RAW_CHUNK_CASES]
                t0, c0 = time.perf_counter(), time.process_time()
                rollout_setups(pool, setups, nthread, ctl)
                wall += time.perf_counter() - t0
                cpu += time.process_time() - c0
                steps += setups[0].nstep * len(setups)
    return steps, wall, cpu

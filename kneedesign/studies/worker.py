"""What runs on a worker (this process, a local process pool or a Dask worker): build a design, run a
batch of cases. Tasks and results are small picklable dataclasses; the MJCF travels as a build folder
path, and a worker that cannot see that folder (a remote Dask worker) rebuilds the design from its
parameters into its own cache.
"""

from __future__ import annotations

import json
import os
import threading
import time
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from kneedesign.errors import DesignCheckError, GeometryError
from kneedesign.metrics import VALUE_METRICS, clean_value
from kneedesign.params import Design
from kneedesign.paths import cache_dir

#: Keys of CaseResult.metrics() stored per case (the metric registry's numeric and boolean metrics).
METRIC_KEYS = tuple(m.name for m in VALUE_METRICS)
_LANE = threading.local()
"""Per thread (a sweep lane): the memory its batches record into (run_cases(records=...)), reused
from batch to batch like the compiled models of :func:`_model`."""


@dataclass(frozen=True)
class BuiltDesign:
    """A built design as the coordinator needs it.

    Attributes:
        hash: design hash (sha256 hex).
        params: `Design.as_dict()` plus `preset`.
        build_dir: build folder (design.json, mjcf/scene.xml).
        postures: name -> kneedesign.sim.engine.Posture.
        error: one-line reason when the build failed (then postures is empty).
        retry: the failure came from the environment (a damaged or unreadable file, a lost worker), not
            from the design, so its cases are run again on resume.
    """

    hash: str
    params: dict
    build_dir: str
    postures: dict = field(default_factory=dict)
    error: str = ""
    retry: bool = False


@dataclass(frozen=True)
class BatchTask:
    """Cases of one design run together through `kneedesign.sim.engine.run_cases`."""

    design: BuiltDesign
    case_ids: tuple[str, ...]
    cases: tuple  # kneedesign.sim.engine.Case
    sample_hz: float
    duration_s: float
    nthread: int
    controller: str = "hold"  # kneedesign.sim.control registry name; "hold" runs the open-loop engine
    terrain: dict | None = None  # {"terrain": kneedesign.sim.terrain as_dict(), "seed": int}; None: the plane
    policy: tuple[str, str] | None = None  # (onnx path, spec) for controller "policy"
    limb_contacts: bool = False  # per-limb contact sensors for held postures too (slip_m, contact metrics)


@dataclass(frozen=True)
class BatchResult:
    case_ids: tuple[str, ...]
    results: tuple[dict, ...]  # per case: status, reason and METRIC_KEYS
    wall_s: float
    worker: str
    stats: dict = field(default_factory=dict)  # where the batch's time went (see run_batch)


def _design(params: dict):
    p = dict(params)
    preset = p.pop("preset", "paper")
    return Design(**p, preset=preset)


def _scene_path(build_dir: Path, design_hash: str) -> Path | None:
    """Scene MJCF of a complete, undamaged build of this design in build_dir (every file checked
    against its manifest), else None."""
    # lazy: the build pulls in trimesh, manifold3d and fcl, +3.2 s on import (min of 3, load 20); the sweep parent
    # imports this module
    from kneedesign.build import verified_build

    j = verified_build(Path(build_dir), design_hash)
    if j is None or j.get("hash") != design_hash:
        return None
    scene = Path(build_dir) / j.get("files", {}).get("scene", "mjcf/scene.xml")
    return scene if scene.is_file() else None


def build_one(params: dict, design_hash: str, build_dir: str) -> BuiltDesign:
    """Build (or reuse) one design into build_dir and read its postures. Never raises for a bad design."""
    try:
        d = _design(params)
        if d.hash != design_hash:
            raise ValueError(f"design hash {d.hash[:12]} != expected {design_hash[:12]} (different kneedesign versions?)")
        out = Path(build_dir)
        if _scene_path(out, d.hash) is None:  # absent, or damaged since: (re)build; the sweep owns OUT/designs
            # lazy: the build pulls in trimesh, manifold3d and fcl, +3.2 s on import (min of 3, load 20); the sweep
            # parent imports this module
            from kneedesign.build import build_design

            build_design(d, out, progress=False, render=False, force=True)
        model = _model(build_dir, d.hash, json.dumps(params, sort_keys=True))
        return BuiltDesign(d.hash, dict(params), str(out), _postures(out, model))
    except Exception as e:  # noqa: BLE001 - a bad design becomes failed rows, the sweep goes on
        msg = str(e).splitlines()[0] if str(e) else ""
        return BuiltDesign(design_hash, dict(params), str(build_dir), {}, error=f"build failed: {type(e).__name__}: {msg}",
                           retry=not isinstance(e, (GeometryError, DesignCheckError)))


def _postures(build_dir: Path, model) -> dict:
    """Postures of a build; a pose the build could not solve (null in design.json) is left out.

    `kneedesign.sim.postures.load_postures` fails on a null pose, so this reads design.json itself and
    uses the engine's pieces for the rest.
    """
    # lazy: the simulation package pulls in mujoco, +0.7 s on import (min of 3, load 20); the sweep parent imports
    # this module
    from kneedesign.sim.engine import Posture
    from kneedesign.sim.postures import crouch_q, resting_posture

    poses = json.loads((build_dir / "design.json").read_text()).get("poses") or {}
    out = {name: Posture.from_dict(name, p["q_rad"], p["base_height_m"])
           for name, p in poses.items() if name in ("stand", "crawl") and p}
    out["crouch"] = resting_posture(model, "crouch", crouch_q())
    return out


@lru_cache(maxsize=4)
def _model(build_dir: str, design_hash: str, params_json: str, trace: bool = False, terrain_json: str = "",
           sample_hz: float = 0.0, every_step: tuple[str, ...] = ()):
    """Compiled MjModel of a design with the engine's sensors (per-limb ones with ``trace``, for
    closed loops) on a terrain (JSON of BatchTask.terrain, "" for the plane), per worker process
    (rebuilt locally if build_dir is not visible). ``sample_hz`` > 0 computes the engine's sensors on
    the sampled steps only (``load_model(sample_hz=...)``), but those named in ``every_step`` (what a
    closed loop's controller observes); 0 on every step."""
    # lazy: the simulation package pulls in mujoco, +0.7 s on import (min of 3, load 20); the sweep parent imports
    # this module
    from kneedesign.sim.engine import load_model
    from kneedesign.sim.terrain import make_terrain

    scene = _scene_path(Path(build_dir), design_hash)
    if scene is None:
        # lazy: the build pulls in trimesh, manifold3d and fcl, +3.2 s on import (min of 3, load 20); the sweep
        # parent imports this module
        from kneedesign.build import build_design

        local = cache_dir() / "study-builds" / design_hash
        if _scene_path(local, design_hash) is None:
            build_design(_design(json.loads(params_json)), local, progress=False, render=False, force=True)
        scene = _scene_path(local, design_hash)
    sampled = sample_hz if sample_hz > 0.0 else None
    keep = frozenset(every_step)
    if not terrain_json:
        return load_model(scene, trace=trace, sample_hz=sampled, every_step=keep)  # held: trace False (faster)
    rec = json.loads(terrain_json)
    params = dict(rec["terrain"])
    return load_model(scene, trace=trace, terrain=make_terrain(params.pop("name"), params), terrain_seed=rec["seed"],
                      sample_hz=sampled, every_step=keep)


def _clean(metrics: dict, retry: bool = False) -> dict:
    out = {"status": metrics.get("status", "error"), "reason": metrics.get("reason", "") or "",
           "retry_on_resume": int(retry)}
    for m in VALUE_METRICS:
        out[m.name] = clean_value(m, metrics.get(m.name), ok=out["status"] == "ok")
    return out


def error_result(reason: str, retry: bool = False) -> dict:
    """The stored result of a case that could not be simulated (status error, one-line reason).

    `retry`: the cause lies outside the case and the design (a damaged build file, a lost worker), so a
    resumed sweep runs the case again."""
    return _clean({"status": "error", "reason": reason.splitlines()[0] if reason else "error"}, retry)


def run_batch(task: BatchTask) -> BatchResult:
    """Run one batch; a failing batch is retried case by case so one bad case cannot sink the others."""
    # lazy: the simulation package pulls in mujoco, +0.7 s on import (min of 3, load 20); the sweep parent imports
    # this module
    from kneedesign.sim.engine import observed_sensors, run_cases

    t0, c0 = time.perf_counter(), time.thread_time()
    worker = f"{os.uname().nodename}:{os.getpid()}"
    d = task.design
    closed = task.controller != "hold"
    try:
        controller = _controller(task) if closed else None
        # a closed loop's sensors at the sample rate too, but those its controller observes (all if it does not say)
        observed = observed_sensors(getattr(controller, "observes", None)) if closed else frozenset()
        model = _model(d.build_dir, d.hash, json.dumps(d.params, sort_keys=True), closed or task.limb_contacts,
                       json.dumps(task.terrain, sort_keys=True) if task.terrain else "",
                       0.0 if observed is None else task.sample_hz, tuple(sorted(observed or ())))
    except Exception as e:  # noqa: BLE001 - a worker must report, not die
        return BatchResult(task.case_ids, tuple(error_result(f"model: {type(e).__name__}: {e}", retry=True)
                                                for _ in task.cases),
                           (time.perf_counter() - t0) / max(1, len(task.cases)), worker)
    stats: dict = {}
    try:
        if not hasattr(_LANE, "records"):
            _LANE.records = {}
        res = run_cases(model, list(task.cases), sample_hz=task.sample_hz, duration_s=task.duration_s,
                        nthread=task.nthread, controller=controller, stats=stats, records=_LANE.records)
        out = tuple(_clean(r.metrics()) for r in res)
    except Exception:  # noqa: BLE001
        out = []
        for c in task.cases:
            try:
                out.append(_clean(run_cases(model, [c], sample_hz=task.sample_hz, duration_s=task.duration_s,
                                            nthread=1, controller=controller)[0].metrics()))
            except Exception as e:  # noqa: BLE001
                out.append(error_result(f"{type(e).__name__}: {e}"))
        out = tuple(out)
    t1 = time.perf_counter()
    wall = t1 - t0
    # step_s: native stepping (wall); score_s: scoring; controller_s, observe_s: a closed loop's controller
    # calls and observations (wall, summed over the batch's rollout threads); the rest of batch_s is set-up;
    # cpu_s: CPU time of this thread; t0/t1: CLOCK_MONOTONIC (perf_counter), comparable
    # across the processes of this machine.
    stats = {"batch_s": wall, "step_s": stats.get("step_s", 0.0), "score_s": stats.get("score_s", 0.0),
             "controller_s": stats.get("controller_s", 0.0), "observe_s": stats.get("observe_s", 0.0),
             "cpu_s": time.thread_time() - c0, "t0": t0, "t1": t1, "lane": f"{worker}:{threading.get_ident()}",
             "steps": stats.get("steps", 0), "nthread": task.nthread}
    return BatchResult(task.case_ids, out, wall / max(1, len(task.cases)), worker, stats)


def _controller(task: BatchTask):
    """The batch's controller (a new one per batch: controllers keep per-batch state)."""
    # lazy: the simulation package pulls in mujoco, +0.7 s on import (min of 3, load 20); the sweep parent imports
    # this module
    from kneedesign.sim.control import make_controller

    if task.controller == "policy":
        file, spec = task.policy
        return make_controller("policy", policy=file, spec=spec)
    return make_controller(task.controller)


def init_process(mkl_threads: int | None = None) -> None:
    """Process-pool initializer: die with the parent (a SIGKILLed sweep must not leave workers behind), and with
    ``mkl_threads`` give MKL (the FEA's PARDISO factorisation) that many threads unless the user's
    ``MKL_NUM_THREADS`` says otherwise: this worker's share of the cores. MKL takes them all by default, and two
    optimiser workers on 2 cores then ran 4 solver threads (FEA CPU per screening trial 20.4 s, 18.3 s with one
    thread each; benchmarks/optimize_time.py, 8 trials). Set before MKL loads (on the first FEA)."""
    if mkl_threads is not None:
        os.environ.setdefault("MKL_NUM_THREADS", str(int(mkl_threads)))
    try:
        import ctypes
        import signal

        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        if os.getppid() == 1:  # parent already gone
            os._exit(1)
    except (OSError, AttributeError):
        pass


def design_params(design: Any) -> dict:
    """Picklable parameters of a Design (`as_dict()` plus its preset label)."""
    return {**design.as_dict(), "preset": design.preset}

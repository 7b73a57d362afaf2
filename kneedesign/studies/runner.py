"""Run a study into an output folder: lock, resume, build designs, run case batches, store, export.

Layout of OUT::

    OUT/study.toml          copy of the definition
    OUT/results.sqlite      table `cases` (one row per finished case) and `meta`
    OUT/results.csv         the same rows (rewritten at the end of each run and by `kneedesign report`)
    OUT/designs/<d>/        one build per design (design.json, mjcf/, meshes/)
    OUT/plots/*.png         figures (kneedesign.studies.plots)

Execution. Designs are built once each (the build cache makes a known design a copy) and in
parallel. Each design's pending cases are cut into batches of ``batch_size`` that go through
`kneedesign.sim.engine.run_cases` (mujoco.rollout threads), dealt round-robin so that batches cost
alike (at least one per lane or worker). Batches run on one of three executors:
in this process (``workers=1``: ``lanes`` batches at a time, so one batch's scoring overlaps another's
rollout), a local process pool (``workers>1``), or a Dask cluster (``scheduler=ADDRESS``, through
``Client.get_executor()``). Only this process writes the store.
"""

from __future__ import annotations

import math
import os
import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, Future, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from kneedesign import MODEL_VERSION, __version__
from kneedesign.errors import InputFileError, KneedesignError, ParameterError
from kneedesign.fsutil import check_out_path, clean_stale_temps, write_text
from kneedesign.progress import ProgressBar
from kneedesign.studies.plots import PLOT_FILES, write_plots
from kneedesign.studies.spec import JOINTS, Plan, PlannedCase, StudySpec, draws, expand, load_study
from kneedesign.studies.store import (RESULTS_CSV, RESULTS_DB, STUDY_COPY, DamagedStoreError, OutLock, ResultStore,
                                      RETRY_SQL, all_columns, check_store, move_aside, write_csv)
from kneedesign.studies.worker import (BatchResult, BatchTask, BuiltDesign, _scene_path, build_one, design_params,
                                       error_result, init_process, run_batch)

#: Reference throughput for dry-run estimates: simulated steps per second per core, scoring included,
#: measured on this 2-core machine with the foundation ANYmal C MJCF (timestep 2 ms, 50 Hz sampling).
REF_STEPS_PER_CORE_S = 2500.0
REF_TIMESTEP_S = 0.002
REF_BUILD_S = 6.0
"""Cold build of one design [s] (for estimates)."""
DEFAULT_LANES = 2
"""Batches in flight in this process (workers == 1): one batch's scoring overlaps another's rollout."""
MAX_RETRIES = 1
"""A batch whose worker process died is resubmitted this many times before its cases become errors."""


@dataclass(frozen=True)
class SweepSummary:
    """What a sweep did. Times in seconds."""

    out_dir: Path
    n_designs: int
    n_cases: int
    n_skipped: int
    n_run: int
    n_failed: int
    build_wall_s: float
    cases_wall_s: float
    wall_s: float
    n_stale: int = 0
    profile: dict = field(default_factory=dict)
    """Where the case time went (:func:`_profile`): summed batch, stepping, scoring and set-up seconds,
    the store's, and the lanes' idle time at the end; empty when nothing ran."""


@dataclass(frozen=True)
class DryRun:
    n_designs: int
    n_cases: int
    n_done: int
    estimate_s: float
    basis: str


def default_out(spec: StudySpec) -> Path:
    return Path("runs") / spec.name


def cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


# ------------------------------------------------------------------------------- plan -> tasks
def engine_case(pc: PlannedCase, built: BuiltDesign, spec: StudySpec):
    """The engine's Case of a planned case (angles to radians, seeded joint noise)."""
    # lazy: the engine pulls in mujoco, +0.7 s on `import kneedesign.studies.runner` (min of 3, load 20); the parent
    # of a sweep (and --dry-run) does not simulate
    from kneedesign.sim.commands import CommandDraw
    from kneedesign.sim.engine import Case

    if pc.posture not in built.postures:
        raise ParameterError(f"posture {pc.posture!r} is not available for this design "
                             f"(has: {', '.join(sorted(built.postures)) or 'none'})")
    _, noise = draws(pc.seed, pc.joint_noise_deg)
    command, draw = (0.0, 0.0, 0.0), None
    if pc.command == "random":
        speed, yaw, resample = spec.command_draw
        draw = CommandDraw(speed_range_m_s=speed, yaw_range_rad_s=yaw, resample_s=resample)
    else:
        command = pc.command
    return Case(name=pc.case_id[:16], slope_rad=math.radians(pc.slope_deg), heading_rad=math.radians(pc.heading_deg),
                friction=pc.friction, base_mass_delta_kg=pc.base_mass_delta_kg, posture=built.postures[pc.posture],
                joint_noise_rad=tuple(zip(JOINTS, map(float, noise))) if pc.joint_noise_deg > 0 else (),
                settle_s=spec.settle_s, hold_kp_nm_rad=spec.hold_kp_nm_rad, seed=pc.seed, command=command,
                command_draw=draw)


def case_row(plan: Plan, pc: PlannedCase, result: dict, wall_s: float) -> dict:
    """The `cases` row of one finished case."""
    sd = plan.designs[pc.design_index]
    params = {k: v for k, v in pc.params().items() if k not in ("controller", "command", "terrain")}
    return {"case_id": pc.case_id, "design_hash": sd.hash, "design_label": sd.label, "design_index": sd.index,
            "preset": sd.design.preset, **sd.design.as_dict(), **params, **pc.columns(),
            **plan.spec.settings, **result, "wall_s": wall_s}


# ----------------------------------------------------------------------------------- executors
class Executor:
    """One of: threads in this process, a local process pool, a Dask client's executor."""

    def __init__(self, workers: int, threads: int | None, scheduler: str | None, lanes: int | None):
        self.scheduler = scheduler
        self.client = None
        self.closed_nthread = None  # rollout threads per closed-loop batch, when not nthread
        self.processes = False  # a local process pool
        self._task_pool = None  # after `heavy`: a maker of one-process pools, one for each task
        self._task_pools: list = []  # (pool, future) of those
        cpus = cpu_count()
        if scheduler:
            try:
                from distributed import Client
            except ImportError as e:  # pragma: no cover - dask is a dependency
                raise ParameterError(f"--scheduler needs dask.distributed ({e})") from None
            _probe_tcp(scheduler)
            try:
                self.client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError, ValueError) as e:
                raise ParameterError(f"--scheduler {scheduler}: cannot connect ({type(e).__name__}: {e})") from None
            self.slots = max(1, sum(self.client.nthreads().values()))
            self.nthread = threads or 1
            self.kind = f"dask {scheduler} ({self.slots} worker threads)"
            self._make = self.client.get_executor
        elif workers > 1:
            self.slots = workers
            self.nthread = threads or max(1, cpus // workers)
            self.kind = f"{workers} worker processes x {self.nthread} rollout threads"
            self.processes = True
            self._make = _process_pool(workers, self.nthread)
        else:
            from concurrent.futures import ThreadPoolExecutor

            self.slots = lanes or DEFAULT_LANES
            self.nthread = threads or cpus
            # closed loops: the lanes already keep the cores busy (one lane's Python overlaps another's
            # stepping); more threads per batch only split each controller call into smaller sub-batches
            # and put 4 threads on 2 cores (measured: paper_fig7_gait's 648-case subset, 2 lanes x 1 thread
            # 86.7 s of cases against 107.6 s with x 2; benchmarks/sweep_throughput.py --closed-loop)
            self.closed_nthread = threads or max(1, cpus // self.slots)
            self.kind = f"this process, {self.slots} lanes x {self.nthread} rollout threads"
            if self.closed_nthread != self.nthread:
                self.kind += f" ({self.closed_nthread} for closed loops)"
            self._make = lambda: ThreadPoolExecutor(self.slots, thread_name_prefix="sweep")
        self.ex = self._make()

    def thread_count(self, closed_loop: bool) -> int:
        """Rollout threads per batch of held postures or of a closed loop."""
        return self.closed_nthread if closed_loop and self.closed_nthread else self.nthread

    def submit(self, fn, *args):
        """The executor's future; when a worker died since the caller last waited (the OOM killer), a future
        that already holds the BrokenExecutor instead of that exception here: the callers re-queue it with the
        dead pool's other futures and renew the pool (a 200-trial search died of it at trial 142)."""
        if self._task_pool is not None:  # `heavy`: a pool of its own
            self._reap()
            pool = self._task_pool()
            fut = pool.submit(fn, *args)
            self._task_pools.append((pool, fut))
            return fut
        try:
            return self.ex.submit(fn, *args)
        except BrokenExecutor as e:
            fut = Future()
            fut.set_exception(e)
            return fut

    def renew(self) -> None:
        """Replace a broken executor (a worker process died)."""
        try:
            self.ex.shutdown(wait=False, cancel_futures=True)
        except TypeError:
            self.ex.shutdown(wait=False)
        self.ex = self._make()

    def heavy(self, most: int, task_bytes: float) -> int:
        """From here on, for up to `most` heavy tasks (an optimisation's converged checks, each needing up to
        `task_bytes` of memory): on a local pool every task gets a new worker process of its own (a process keeps
        the heap of its largest task, and one killed by the OOM killer takes no other task with it), with MKL on
        cores // k threads, for k = min(workers, most, available memory // task_bytes), at least one: returned, as
        how many to run at once. Other executors keep their slots (a cluster's memory is its own)."""
        if not self.processes:
            return max(1, min(self.slots, most))
        avail = _available_memory_bytes()
        k = max(1, int(min(self.slots, most, avail / task_bytes)))  # unknown memory (inf) bounds nothing (inf // x: nan)
        threads = max(1, cpu_count() // k)
        self._task_pool = _process_pool(1, threads)
        self.kind = (f"{k} at a time, a new worker process x {threads} threads each ({avail / 1e9:.1f} GB "
                     f"available, {task_bytes / 1e9:.1f} GB for each)")
        self.ex.shutdown(wait=False)  # the search's workers (idle by now) give their memory back
        return k

    def _reap(self) -> None:
        """Shut down the pools of `heavy` tasks that are done (their one worker exits)."""
        for pool, fut in [pf for pf in self._task_pools if pf[1].done()]:
            pool.shutdown(wait=True)
            self._task_pools.remove((pool, fut))

    def close(self) -> None:
        try:
            for pool, _ in self._task_pools:
                pool.shutdown(wait=True)
            self._task_pools.clear()
            self.ex.shutdown(wait=True)
        finally:
            if self.client is not None:
                self.client.close()


def _process_pool(workers: int, mkl_threads: int | None):
    """A maker of pools of `workers` spawned worker processes (`init_process`: they die with this one; MKL gets
    `mkl_threads` threads each, None: its default)."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    return lambda: ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"), initializer=init_process,
                                       initargs=(mkl_threads,))


def _available_memory_bytes() -> float:
    """Memory the kernel could give new processes without swapping (Linux's MemAvailable), else the free
    physical pages; infinity when neither can be read."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except (OSError, ValueError, IndexError):
        pass
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return math.inf


def _probe_tcp(address: str) -> None:
    """A tcp:// scheduler that refuses the connection is an error at once (Dask's client would retry
    until its timeout). Other address kinds are left to Dask."""
    import socket
    from urllib.parse import urlsplit

    if not address.startswith("tcp://"):
        return
    try:
        u = urlsplit(address)
        host, port = u.hostname, u.port
    except ValueError as e:
        raise ParameterError(f"--scheduler {address}: not a tcp://host:port address ({e})") from None
    if not host or port is None:
        raise ParameterError(f"--scheduler {address}: not a tcp://host:port address")
    try:
        socket.create_connection((host, port), timeout=10).close()
    except OSError as e:
        raise ParameterError(f"--scheduler {address}: cannot connect ({e.strerror or e})") from None


def _build_designs(plan: Plan, out: Path, need: list[int], ex: Executor | None, log) -> dict[int, BuiltDesign]:
    """Build the designs `need` (indices) into OUT/designs/, in parallel; failures come back as errors."""
    jobs = {}
    for i in need:
        sd = plan.designs[i]
        jobs[i] = (design_params(sd.design), sd.hash, str(out / "designs" / f"d{i:03d}-{sd.design.preset}-{sd.hash[:8]}"))
    todo = [i for i in need if _scene_path(Path(jobs[i][2]), jobs[i][1]) is None]
    built: dict[int, BuiltDesign] = {}
    if todo:
        log(f"building {len(todo)} design(s)")
    if ex is not None and ex.client is not None:
        futs = {i: ex.submit(build_one, *jobs[i]) for i in need}
        return {i: f.result() for i, f in futs.items()}
    if len(todo) > 1:
        with _process_pool(min(len(todo), cpu_count()), None)() as pool:
            futs = {i: pool.submit(build_one, *jobs[i]) for i in todo}
            built.update({i: f.result() for i, f in futs.items()})
    for i in need:  # the rest: already built (or a single one), quick in this process
        if i not in built:
            built[i] = build_one(*jobs[i])
    return built


# ------------------------------------------------------------------------------------- running
def clean_out(out: Path) -> None:
    """Remove the temporaries that killed runs left in OUT, OUT/designs and OUT/plots (only the tool's own,
    only of dead processes: see kneedesign.fsutil.clean_stale_temps)."""
    for folder in (out, out / "designs", out / "plots"):
        clean_stale_temps(folder)


def _open_store(spec: StudySpec, out: Path, resume: bool, log) -> ResultStore:
    db = out / RESULTS_DB
    existed = db.is_file()
    try:
        store = ResultStore(db)
    except DamagedStoreError as e:
        if resume:
            raise
        aside = move_aside(db)
        log(f"--no-resume: {db} is damaged ({e.reason}); moved it aside to {aside.name} and starting afresh")
        store, existed = ResultStore(db), False
    meta = store.meta()
    if existed and meta:
        same = meta.get("definition_hash") == spec.definition_hash
        n = store.count()
        if resume and not same:
            store.close()
            raise InputFileError(
                f"{spec.path}: the study definition differs from the one in {db} ({n} results, study "
                f"{meta.get('name')!r}); rerun with --no-resume to discard them, or choose another --out")
        if not resume:
            log(f"--no-resume: discarding {n} previous result(s) in {out}")
            store.clear()
            (out / RESULTS_CSV).unlink(missing_ok=True)
            for name in PLOT_FILES:  # only the figures the sweep writes; anything else in plots/ stays
                (out / "plots" / name).unlink(missing_ok=True)
    if not store.meta():
        store.set_meta({"definition_hash": spec.definition_hash, "name": spec.name, "kneedesign_version": __version__,
                        "model_version": MODEL_VERSION, "created_at": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
    write_text(out / STUDY_COPY, spec.text)
    return store


def run_study(study: StudySpec | Plan | Path | str, out: Path | None = None, workers: int = 1, threads: int | None = None,
              scheduler: str | None = None, resume: bool = True, progress: bool = True, plots: bool = True,
              lanes: int | None = None, log: Callable[[str], None] | None = None) -> SweepSummary:
    """Run (or resume) a study into `out`. See the module docstring.

    Args:
        study: a StudySpec, the path of a study TOML file, or a Plan: ``expand(spec)`` with a subset
            of its cases (they keep their ids, so the full study resumes from them).
        out: output folder (default runs/<study name>/).
        workers: local worker processes (1 = this process).
        threads: mujoco.rollout threads per batch (default: cores / workers, and in this process cores /
            lanes for closed-loop controllers; 1 on Dask).
        scheduler: Dask scheduler address (tcp://host:port); overrides workers.
        resume: skip finished cases; False discards OUT's previous results.
        progress: show a progress bar (stderr).
        plots: write OUT/plots/ at the end.
        lanes: batches run at once in this process when workers == 1 (default 2).
        log: where one-line messages go (default: stderr).
    """
    t_start = time.perf_counter()
    plan = study if isinstance(study, Plan) else None
    spec = plan.spec if plan else study if isinstance(study, StudySpec) else load_study(study)
    if workers < 1:
        raise ParameterError(f"--workers={workers}: valid range [1, 256]")
    if threads is not None and threads < 1:
        raise ParameterError(f"--threads={threads}: valid range [1, 256]")
    plan = plan or expand(spec)
    out = check_out_path(Path(out) if out is not None else default_out(spec), "--out")
    log = log or _stderr
    # a cluster is reached before OUT is touched: a bad address must not leave a store behind
    ex = Executor(workers, threads, scheduler, lanes) if scheduler else None
    try:
        with OutLock(out):
            clean_out(out)
            store = _open_store(spec, out, resume, log)
            try:
                return _run(plan, out, store, workers, threads, scheduler, progress, plots, lanes, log, t_start, ex)
            finally:
                store.close()
    finally:
        if ex is not None:
            ex.close()


def _stderr(msg: str) -> None:
    import sys

    sys.stderr.write(msg + "\n")


def _run(plan, out, store, workers, threads, scheduler, progress, plots, lanes, log, t_start,
         cluster: Executor | None = None) -> SweepSummary:
    spec = plan.spec
    finished = store.finished_ids()
    planned_ids = {c.case_id for c in plan.cases}
    retry = len(store.retry_ids() & planned_ids)
    if retry:
        log(f"retrying {retry} case(s) that failed last time for a reason outside the case (build, model file "
            "or worker)")
    stale = len(finished - planned_ids)
    if stale:
        log(f"note: {stale} stored result(s) are not part of this plan (design model version changed?); kept")
    pending = [c for c in plan.cases if c.case_id not in finished]
    need = sorted({c.design_index for c in pending})
    n_failed = 0
    ex = cluster or (Executor(workers, threads, scheduler, lanes) if pending else None)
    try:
        t0 = time.perf_counter()
        built = _build_designs(plan, out, need, ex, log) if pending else {}
        build_wall = time.perf_counter() - t0
        batches, immediate = [], []
        for i in need:
            b = built[i]
            mine = [c for c in pending if c.design_index == i]
            if b.error:
                immediate += [(c, error_result(b.error, retry=b.retry)) for c in mine]
                continue
            ready = []
            for c in mine:
                try:
                    ready.append((c, engine_case(c, b, spec)))
                except KneedesignError as e:
                    immediate.append((c, error_result(str(e))))
            for controller, terrain in dict.fromkeys((c.controller, c.terrain) for c, _ in ready):
                same = [(c, e) for c, e in ready if (c.controller, c.terrain) == (controller, terrain)]
                for chunk in _deal(same, spec.batch_size, ex.slots):
                    batches.append(BatchTask(b, tuple(c.case_id for c, _ in chunk), tuple(e for _, e in chunk),
                                             spec.sample_hz, spec.duration_s,
                                             ex.thread_count(controller != "hold"),
                                             controller=controller,
                                             terrain=None if terrain == "plane" else spec.terrain(terrain),
                                             policy=spec.policy if controller == "policy" else None,
                                             limb_contacts=spec.limb_contacts))
        by_id = {c.case_id: c for c in pending}
        t1 = time.perf_counter()
        stats: list[dict] = []
        with ProgressBar(progress, "cases", len(plan.cases), len(finished), ex.kind if ex else "", rate=True) as bar:
            if immediate:
                store.add_many(case_row(plan, c, r, 0.0) for c, r in immediate)
            for _ in immediate:
                n_failed += 1
                bar.advance()
            n_failed += _drain(ex, batches, store, plan, by_id, bar, stats) if batches else 0
        t2 = time.perf_counter()
        cases_wall = t2 - t1
        profile = _profile(stats, t1, t2, ex.slots if ex else 1) if stats else {}
    finally:
        if ex is not None and ex is not cluster:  # the caller closes its cluster
            ex.close()
    rows = store.rows()
    write_csv(rows, out / RESULTS_CSV, [n for n, _ in all_columns()])
    if plots and rows:
        write_plots(rows, out / "plots", title=spec.name)
    return SweepSummary(out_dir=out, n_designs=len(plan.designs), n_cases=len(plan.cases), n_skipped=len(finished & planned_ids),
                        n_run=len(pending), n_failed=n_failed, build_wall_s=build_wall if pending else 0.0,
                        cases_wall_s=cases_wall if pending else 0.0, wall_s=time.perf_counter() - t_start, n_stale=stale,
                        profile=profile if pending else {})


def _profile(stats: list[dict], t_start: float, t_end: float, slots: int) -> dict:
    """Sum the batches' stats (kneedesign.studies.worker.run_batch) into the sweep's profile [s]:
    ``batch_s`` (batch wall times summed), ``step_s`` (native stepping), ``score_s``, ``controller_s`` and
    ``observe_s`` (closed loops), ``setup_s`` (the rest of the batches: case fields, initial states, the
    closed loop's copies, metrics), ``store_s`` (SQLite rows and commits),
    ``tail_idle_s`` (per lane, from its last batch's end to the end of the cases; lanes that ran no
    batch count whole), ``batches``, ``steps`` and ``lanes``."""
    out = {k: sum(s.get(k, 0.0) for s in stats)
           for k in ("batch_s", "step_s", "score_s", "controller_s", "observe_s", "store_s", "steps")}
    out["setup_s"] = out["batch_s"] - out["step_s"] - out["score_s"] - out["controller_s"] - out["observe_s"]
    last: dict[str, float] = {}
    for s in stats:
        if "lane" in s:
            last[s["lane"]] = max(last.get(s["lane"], t_start), s["t1"])
    ends = sorted(last.values()) + [t_start] * max(0, slots - len(last))
    out["tail_idle_s"] = sum(max(0.0, t_end - e) for e in ends)
    out["batches"] = len(stats)
    out["lanes"] = max(slots, len(last))
    return out


def deal_batches(items: list, batch_size: int, slots: int) -> list[list]:
    """The sweep's batching of ``items`` (see :func:`_deal`), for benchmarks that run batches themselves."""
    return _deal(items, batch_size, slots)


def _deal(items: list, batch_size: int, slots: int) -> list[list]:
    """Cut ``items`` into batches of at most ``batch_size``, dealt round-robin: every batch gets the same
    mix of postures, slopes and frictions, so batches cost about the same (a batch of only crawl cases
    took 2.1x one of only stand cases on the paper design). Their number is a multiple of ``slots``
    when there are enough items, so parallel lanes finish together: 208 trotting cases in batches of
    32 were 7 batches, and one lane idled through the last (5 % of the closed-loop benchmark's lane
    time); now 8 of 26."""
    if not items:
        return []
    n = -(-len(items) // batch_size)
    n = min(len(items), -(-n // slots) * slots)
    return [items[j::n] for j in range(n)]


def _drain(ex: Executor, batches: list[BatchTask], store: ResultStore, plan: Plan, by_id: dict, bar,
           stats: list | None = None) -> int:
    """Submit batches (a bounded number in flight) and store each result as it arrives (one commit per
    batch); each batch's stats, with the store's time as ``store_s``, go to ``stats``."""
    queue = deque(batches)
    inflight: dict = {}
    retries: dict[int, int] = {}
    limit = 2 * ex.slots
    n_failed = 0
    while queue or inflight:
        while queue and len(inflight) < limit:
            task = queue.popleft()
            inflight[ex.submit(run_batch, task)] = task
        done, _ = wait(list(inflight), return_when=FIRST_COMPLETED)
        broken = False
        for fut in done:
            task = inflight.pop(fut)
            try:
                res: BatchResult = fut.result()
            except BrokenExecutor as e:
                broken = True
                k = id(task)
                if retries.get(k, 0) < MAX_RETRIES:
                    retries[k] = retries.get(k, 0) + 1
                    queue.appendleft(task)
                    continue
                res = BatchResult(task.case_ids, tuple(error_result(f"worker process died: {e}", retry=True)
                                                       for _ in task.cases), 0.0, "")
            except Exception as e:  # noqa: BLE001 - e.g. a Dask worker lost; the sweep goes on
                res = BatchResult(task.case_ids, tuple(error_result(f"{type(e).__name__}: {e}", retry=True)
                                                       for _ in task.cases), 0.0, "")
            t0 = time.perf_counter()
            store.add_many(case_row(plan, by_id[cid], r, res.wall_s) for cid, r in zip(res.case_ids, res.results))
            if stats is not None:
                stats.append({**res.stats, "store_s": time.perf_counter() - t0})
            for r in res.results:
                n_failed += r["status"] != "ok"
                bar.advance()
        if broken:
            for fut, task in list(inflight.items()):  # the other futures of a broken pool fail too
                queue.appendleft(task)
            inflight.clear()
            ex.renew()
    return n_failed


# ------------------------------------------------------------------------------------- dry run
def dry_run(study: StudySpec | Path | str, out: Path | None = None, workers: int = 1,
            threads: int | None = None, resume: bool = True) -> DryRun:
    """Count designs and cases (and those already in OUT, unless not `resume`) and estimate the
    duration. Writes nothing; a damaged store is an error as for the sweep itself."""
    spec = study if isinstance(study, StudySpec) else load_study(study)
    plan = expand(spec)
    out = Path(out) if out is not None else default_out(spec)
    done, walls = set(), []
    db = out / RESULTS_DB
    if db.is_file() and resume:
        import sqlite3

        check_store(db)
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True)
        try:
            meta = dict(con.execute("SELECT key, value FROM meta"))
            if meta.get("definition_hash") == spec.definition_hash:
                have = {r[1] for r in con.execute("PRAGMA table_info(cases)")}
                where = f" WHERE NOT ({RETRY_SQL})" if "retry_on_resume" in have else ""
                for cid, w in con.execute(f"SELECT case_id, wall_s FROM cases{where}"):
                    done.add(cid)
                    if w:
                        walls.append(float(w))
        except sqlite3.DatabaseError:
            pass
        finally:
            con.close()
    todo = [c for c in plan.cases if c.case_id not in done]
    cores = cpu_count()
    lanes = workers if workers > 1 else DEFAULT_LANES
    if len(walls) >= 8:
        per_case = sum(walls) / len(walls) / lanes  # wall_s is a per-worker share of its batch time
        basis = f"{len(walls)} finished cases in {out}"
    else:
        steps = spec.duration_s / REF_TIMESTEP_S
        per_case = steps / (REF_STEPS_PER_CORE_S * cores)
        basis = f"reference rate {REF_STEPS_PER_CORE_S:g} steps/s per core x {cores} cores"
    n_builds = len({c.design_index for c in todo})
    est = len(todo) * per_case + REF_BUILD_S * math.ceil(n_builds / cores)
    return DryRun(len(plan.designs), len(plan.cases), len(plan.cases) - len(todo), est, basis)


__all__ = ["DryRun", "SweepSummary", "case_row", "cpu_count", "deal_batches", "default_out", "dry_run", "engine_case",
           "run_study"]

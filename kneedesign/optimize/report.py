"""The end of a run: Pareto front, converged verification of the finalists and the baseline, gains, and the
output files (trials.csv, pareto.csv, finalists.csv/json, plots/front.png, plots/hypervolume.png).

Gains over the baseline are in per cent of the baseline's value, signed so that a positive gain is better:
``100 (b - x) / |b|`` for a minimised metric (mass), ``100 (x - b) / |b|`` for a maximised one (SF, GIIM).
The screening error of a finalist is ``(SF_screening - SF_converged) / SF_converged``; the safety factor
a screening trial would have needed to guarantee the required converged one on these finalists is
``required x max(SF_screening / SF_converged)``. The calibrated margin (:func:`screening_calibration`, written
into finalists.json for ``screening_safety_factor = "calibrated"`` in the next run) adds the ratios' spread; it
is calibrated on the checks that converged only (those stopped unconverged are listed, ``left_out_unconverged``).

Feasibility is judged with the run's own screening threshold (:func:`feasible` with the spec): a resumed run
whose calibrated threshold moved re-judges the earlier trials by their stored safety factors.
"""

from __future__ import annotations

import io
import json
import math
import time
from concurrent.futures import FIRST_COMPLETED, BrokenExecutor, CancelledError, Future, wait
from pathlib import Path

import numpy as np

from kneedesign.fsutil import write_bytes, write_text
from kneedesign.optimize.evaluate import TrialResult
from kneedesign.optimize.front import hypervolume_history, losses, nondominated_ranks
from kneedesign.optimize.runner import VALID, _task
from kneedesign.optimize.spec import CHECKS, OptimizeSpec
from kneedesign.studies.store import write_csv

#: memory a converged check may take (`_run_checks` runs as many at once as the available memory holds): the first
#: print's, refined to 133 k elements, peaked at 8.3 GB, and the element cap (loads.check.MAX_ELEMENTS, 160 k) at
#: that 62 kB per element is 10 GB
VERIFY_CHECK_BYTES = 10.5e9
#: metrics in every table, in this order (SI)
METRIC_COLUMNS = ("added_mass_kg", "total_mass_kg", "min_safety_factor", "giim_mean_rad", "giim_min_rad",
                  "cog_height_crawl_m", "min_wall_m", "cases_failed", "cases_fell", "fea_elements", "fea_converged")
#: what gains are reported on, with the better direction
GAIN_METRICS = (("added_mass_kg", "min"), ("min_safety_factor", "max"), ("giim_mean_rad", "max"))
SECONDS = ("build_s", "fea_s", "sim_s", "sampler_s", "build_cpu_s", "fea_cpu_s", "sim_cpu_s")
FRONT_METRICS = ("added_mass_kg", "min_safety_factor", "giim_mean_rad")
LABELS = {"added_mass_kg": ("added mass [kg]", 1.0), "total_mass_kg": ("robot mass [kg]", 1.0),
          "min_safety_factor": ("min safety factor", 1.0), "giim_mean_rad": ("mean GIIM [deg]", 180 / math.pi),
          "giim_min_rad": ("min GIIM [deg]", 180 / math.pi), "cog_height_crawl_m": ("crawl CoG height [m]", 1.0),
          "min_wall_m": ("thinnest wall [mm]", 1000.0)}


def _num(v) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and v is not None else math.nan


def _result(t) -> dict:
    return t.user_attrs.get("result") or {}


def constraints(t, spec: OptimizeSpec | None = None) -> dict:
    """The trial's constraint values (<= 0 feasible); with `spec`, the safety-factor one of a screening trial
    against the spec's (perhaps recalibrated) screening threshold, from the trial's stored safety factor."""
    cons = dict(t.constraints)
    if spec is None or spec.required_sf is None or "min_safety_factor" not in cons:
        return cons
    if _result(t).get("fea_level", "screening") == "screening" and spec.screening_sf:
        sf = _num((t.user_attrs.get("metrics") or {}).get("min_safety_factor"))
        if math.isfinite(sf):
            cons["min_safety_factor"] = (spec.screening_sf - sf) / spec.screening_sf
    return cons


def feasible(t, spec: OptimizeSpec | None = None) -> bool:
    return t.state.name == "COMPLETE" and all(v <= 0 for v in constraints(t, spec).values())


def screening_calibration(ratios: list[float], required_sf: float | None) -> dict:
    """The screening margin calibrated from the verified finalists' SF_screening / SF_converged ratios: their
    largest plus their spread (sample standard deviation; 0 for one finalist), at least 1. None values
    without a verified finalist or a required SF."""
    r = np.array([x for x in ratios if math.isfinite(x)], float)
    if not len(r) or required_sf is None:
        return {"n": int(len(r)), "ratio_max": None, "ratio_spread": None, "margin": None,
                "screening_safety_factor": None}
    spread = float(np.std(r, ddof=1)) if len(r) > 1 else 0.0
    margin = max(1.0, float(r.max()) + spread)
    return {"n": int(len(r)), "ratio_max": float(r.max()), "ratio_spread": spread, "margin": margin,
            "screening_safety_factor": float(required_sf * margin)}


def trial_row(spec: OptimizeSpec, t, rank: int | None) -> dict:
    """The trials.csv row of an Optuna FrozenTrial."""
    ua, res = t.user_attrs, _result(t)
    m = ua.get("metrics") or {}
    row = {"number": t.number, "state": t.state.name, "feasible": feasible(t, spec), "pareto_rank": rank,
           "status": ua.get("status", ""), "reason": ua.get("reason", ""), "design_hash": ua.get("design_hash", ""),
           "fea_level": res.get("fea_level", ""), "baseline": bool(ua.get("baseline", False))}
    row.update({d.name: t.params.get(d.name) for d in spec.space})
    row.update({k: _num(m.get(k)) for k in METRIC_COLUMNS})
    checks = res.get("checks") or {}
    row.update({f"check_{k}": checks.get(k) for k in CHECKS})
    cons = constraints(t, spec)
    row.update({f"c_{k}": cons.get(k) for k in _constraint_names(spec)})
    sec = res.get("seconds") or {}
    row.update({k: _num(sec.get(k)) for k in SECONDS})
    row["wall_s"] = t.duration.total_seconds() if t.duration is not None else math.nan
    row["worker"] = res.get("worker", "")
    return row


def _constraint_names(spec: OptimizeSpec) -> list[str]:
    out = [VALID]
    if spec.required_sf is not None:
        out.append("min_safety_factor")
    out += list(spec.checks)
    if spec.min_wall_m is not None:
        out.append("min_wall_m")
    return out


def _columns(spec: OptimizeSpec) -> list[str]:
    return (["number", "state", "feasible", "pareto_rank", "status", "reason", "design_hash", "fea_level",
             "baseline"] + [d.name for d in spec.space] + list(METRIC_COLUMNS) + [f"check_{k}" for k in CHECKS]
            + [f"c_{k}" for k in _constraint_names(spec)] + list(SECONDS) + ["wall_s", "worker"])


def gain_pct(x: float, base: float, direction: str) -> float | None:
    """Per-cent gain of `x` over `base`, positive = better (see the module docstring)."""
    if not (math.isfinite(x) and math.isfinite(base)) or base == 0:
        return None
    g = 100.0 * (x - base) / abs(base)
    return float(-g if direction == "min" else g)


def _metrics_of(res: TrialResult | None, trial=None) -> dict:
    if res is not None:
        return {k: _num(v) for k, v in res.metrics.items()}
    return {k: _num(v) for k, v in (trial.user_attrs.get("metrics") or {}).items()}


def _run_checks(ex, evaluator, jobs: list[tuple[str, object]], log) -> dict[str, Future]:
    """Run the converged checks `jobs` ((key, task) pairs), each in a new process, as many at once as the memory
    holds at VERIFY_CHECK_BYTES each (`Executor.heavy`); the futures by key, in the jobs' order. A check whose
    worker died while they ran two or more at a time (most likely the OOM killer) runs again, it and the rest one
    at a time; one that died one at a time keeps its BrokenExecutor (reported as such).

    Each in a new process: a search worker keeps the heap of its largest trial (7.8 and 8.8 GB resident after the
    200-trial search) and a check beside such an idle worker had that much less; one died. Two at once were
    OOM-killed on 24 GB before the PARDISO leak's fix (2026-12-18: 13-15 GB a check then, 5.7-8.3 GB since)."""
    at_once = ex.heavy(len(jobs), VERIFY_CHECK_BYTES)
    if at_once > 1:
        log(f"verifying {ex.kind}")
    pending, running, done = list(jobs), {}, {}
    while pending or running:
        while pending and len(running) < at_once:
            key, task = pending.pop(0)
            running[ex.submit(evaluator, task)] = (key, task, time.perf_counter())
        finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
        for f in [f for f in running if f in finished]:  # in the order they started
            key, task, t0 = running.pop(f)
            what = "the baseline" if key == "baseline" else f"trial {key}"
            try:
                err = f.exception()
            except CancelledError as e:  # a cluster's (Dask) future; reported with the others below
                err = e
            if at_once > 1 and isinstance(err, BrokenExecutor):
                log(f"the worker of {what}'s converged check died with checks running {at_once} at a time (most "
                    "likely the OOM killer): it runs again, and the checks left one at a time")
                at_once = ex.heavy(1, VERIFY_CHECK_BYTES)
                pending.insert(0, (key, task))
                continue
            done[key] = f
            res = None if err is not None else f.result()
            ok = res is not None and res.status == "ok"
            got = f"min SF {res.metrics.get('min_safety_factor', math.nan):.2f}" if ok else "failed"
            log(f"  checked {what} ({len(done)}/{len(jobs)}): {got}, {time.perf_counter() - t0:.0f} s")
    return {key: done[key] for key, _ in jobs}


def finish(optuna, spec: OptimizeSpec, study, out: Path, ex, evaluator, nthread: int, log) -> dict:
    """Front, verification, baseline and output files; returns the finalists.json content."""
    trials = study.get_trials(deepcopy=False)
    complete = [t for t in trials if t.state.name == "COMPLETE"]
    feas = [t for t in complete if feasible(t, spec)]
    dirs = [d for _, d in spec.objectives]
    L = losses(np.array([t.values for t in feas], float).reshape(len(feas), len(dirs)), dirs)
    ranks = nondominated_ranks(L) if len(feas) else np.zeros(0, int)
    rank_of = {t.number: int(r) for t, r in zip(feas, ranks)}
    order = sorted(range(len(feas)), key=lambda i: (ranks[i], L[i, 0], feas[i].number))
    cands, seen = [], set()
    for i in order:
        h = feas[i].user_attrs.get("design_hash")
        if h not in seen:
            seen.add(h)
            cands.append(feas[i])
        if len(cands) >= spec.finalists:
            break
    # the `[study] enqueue` presets' trials are verified too, feasible in screening or not: the designs a study
    # compares against (the shipped one) compete as finalists on their converged checks, so a preset that the
    # screening margin alone cannot decide is still ranked (and its screening error calibrates the margin)
    verify = spec.screening and spec.needs_fea
    n_best = len(cands)
    enqueued = [t for t in complete if t.user_attrs.get("enqueued")] if verify and spec.finalists > 0 else []
    for t in enqueued:
        h = t.user_attrs.get("design_hash")
        others = [v for k, v in constraints(t, spec).items() if k != "min_safety_factor"]  # all but the screening SF
        if h not in seen and all(v <= 0 for v in others):
            seen.add(h)
            cands.append(t)
    n_listed = len(cands)
    # the margin cuts both ways: a trial it left out that meets every other constraint, screens at least at the
    # required factor itself and is better on the primary objective than every candidate may pass converged (the
    # 200-trial study's trial 177: screened 2.28 < 2.4, converged 2.38, 29.5 g lighter than the shipped design it
    # recommended), so the best `finalists` of those are verified too
    near = near_feasible(complete, cands, spec, seen) if verify and spec.finalists > 0 else []
    for t in near:
        seen.add(t.user_attrs.get("design_hash"))
        cands.append(t)
    near_numbers = {t.number for t in near}
    t0 = time.perf_counter()
    futures: dict[str, Future] = {}
    if spec.finalists > 0:
        extra = f" and {n_listed - n_best} enqueued preset(s)" if n_listed > n_best else ""
        extra += f" and {len(near)} trial(s) below the screening margin" if near else ""
        log(f"verifying: the baseline, {n_best} finalist(s){extra} with the converged FEA" if verify else
            "evaluating the baseline")
        jobs = [("baseline", _task(spec, out, -1, {}, "converged", nthread, pictures=True))]
        if verify:
            jobs += [(str(t.number), _task(spec, out, t.number, dict(t.params), "converged", nthread, stages=("fea",),
                                           pictures=True)) for t in cands]
        futures = _run_checks(ex, evaluator, jobs, log)
    got = {}
    for k, f in futures.items():
        try:
            got[k] = f.result()
        except BrokenExecutor as e:  # killed, alone in its pool: most likely by the OOM killer
            got[k] = TrialResult("error", f"worker process died during the converged check ({str(e).splitlines()[0]}): "
                                          "one refined for a log's samples can take 9 GB or more, so other jobs' memory "
                                          "may have run the machine out")
        except Exception as e:  # noqa: BLE001 - a lost worker
            got[k] = TrialResult("error", f"worker: {type(e).__name__}: {e}".splitlines()[0])
    verify_s = time.perf_counter() - t0
    base = got.get("baseline")
    base_m = _metrics_of(base) if base is not None and base.status == "ok" else {}
    finalists, dropped = [], []
    for t in cands:
        scr = _metrics_of(None, t)
        conv = dict(scr)
        res = got.get(str(t.number))
        entry = {"trial": t.number, "design_hash": t.user_attrs.get("design_hash"), "params": dict(t.params),
                 "pareto_rank": rank_of.get(t.number), "enqueued": t.user_attrs.get("enqueued"),
                 "below_screening_margin": t.number in near_numbers,
                 "screening": _clean(scr)}
        if verify:
            if res is None or res.status != "ok":
                entry["converged"] = None
                entry["reason"] = res.reason if res is not None else "not verified"
                dropped.append(entry)
                continue
            for k in ("min_safety_factor", "fea_elements", "fea_converged"):
                conv[k] = _num(res.metrics.get(k))
            s, c = scr.get("min_safety_factor", math.nan), conv["min_safety_factor"]
            entry["sf_error"] = (s - c) / c if math.isfinite(s) and math.isfinite(c) and c > 0 else None
            entry["sf_cases"] = {"screening": _result(t).get("sf_cases") or {}, "converged": res.sf_cases}
            entry["loadcheck"] = str(Path("designs") / (entry["design_hash"] or "")[:16] / "loadcheck-converged"
                                     / "loadcheck.json")
        entry["verified"] = verify
        entry["converged"] = _clean(conv)  # without screening FEA the trial's own values are final
        entry["gain_pct"] = {k: gain_pct(conv.get(k, math.nan), base_m.get(k, math.nan), d)
                             for k, d in _gain_metrics(spec)} if base_m else {}
        sf = conv.get("min_safety_factor", math.nan)
        if spec.required_sf is not None and not sf >= spec.required_sf:
            entry["reason"] = f"converged min safety factor {sf:.3f} < required {spec.required_sf:g}"
            dropped.append(entry)
        else:
            finalists.append(entry)
    key, direction = spec.objectives[0]
    finalists.sort(key=lambda e: _sort_key(e["converged"].get(key), direction))
    for i, e in enumerate(finalists, 1):
        e["rank"] = i
    checked = [e for e in finalists + dropped if e.get("sf_error") is not None]
    errors = [e["sf_error"] for e in checked]
    ratios = [1 + x for x in errors]
    # the margin is calibrated on the checks that converged: a check stopped on the element cap or the budget
    # has no converged SF to measure the screening against (on a re-entrant crease its peak grows at every
    # level: the 200-trial run's trial 152, 15.0 -> 23.9 MPa over 7 levels, SF 2.80 screened, 1.76 at the cap,
    # would have put the margin at 1.87, screening SF 3.75, above the shipped default's own 2.31)
    stopped_short = [e["converged"].get("fea_converged") == 0.0 for e in checked]
    unsettled = [e["trial"] for e, short in zip(checked, stopped_short) if short]
    settled = [1 + e["sf_error"] for e, short in zip(checked, stopped_short) if not short]
    summary = {
        "study": spec.name, "definition_hash": spec.definition_hash,
        "objectives": [list(o) for o in spec.objectives],
        "required_safety_factor": spec.required_sf, "screening_safety_factor": spec.screening_sf,
        "fea_level": "screening" if spec.screening else "converged",
        "trials": {"total": len(trials), "complete": len(complete), "feasible": len(feas),
                   "failed": sum(t.state.name == "FAIL" for t in trials), "front": int(np.sum(ranks == 0))},
        "baseline": None if base is None else {
            "design_hash": base.design_hash, "status": base.status, "reason": base.reason,
            "metrics": _clean(base_m), "checks": base.checks, "sf_cases": base.sf_cases,
            "loadcheck": str(Path("designs") / base.design_hash[:16] / "loadcheck-converged" / "loadcheck.json")
            if base.design_hash and spec.needs_fea else None},
        "finalists": finalists, "dropped": dropped,
        # the design the study recommends: the best finalist by the primary objective (converged values)
        "recommended": None if not finalists else {
            "trial": finalists[0]["trial"], "design_hash": finalists[0]["design_hash"],
            "enqueued": finalists[0]["enqueued"], "objective": key,
            "value": finalists[0]["converged"].get(key)},
        "screening_error": {"n": len(errors), "mean_abs": float(np.mean(np.abs(errors))) if errors else None,
                            "max": float(max(errors)) if errors else None,
                            "min": float(min(errors)) if errors else None,
                            "needed_screening_safety_factor": float(spec.required_sf * max(ratios))
                            if errors and spec.required_sf else None},
        "screening_calibration": {**screening_calibration(settled, spec.required_sf), "left_out_unconverged": unsettled},
        "timings": _timings(trials, verify_s),
    }
    rows = [trial_row(spec, t, rank_of.get(t.number)) for t in trials]
    _write_tables(spec, out, rows, summary)
    _write_plots(spec, out, trials, rank_of, summary)
    return summary


def near_feasible(complete, cands, spec: OptimizeSpec, seen: set) -> list:
    """The trials the screening margin left out that may still pass converged, best first, at most
    `spec.finalists`: every constraint but the screening SF met, a screening SF of at least the required one, better
    on the primary objective than every candidate in `cands` (so only a lighter design than any the study would
    verify), one per design hash not in `seen`."""
    if spec.required_sf is None:
        return []
    direction = spec.objectives[0][1]
    bound = min((_sort_key(t.values[0], direction) for t in cands if t.values), default=math.inf)
    out, hashes = [], set(seen)
    for t in sorted(complete, key=lambda t: (_sort_key(t.values[0] if t.values else None, direction), t.number)):
        if _sort_key(t.values[0] if t.values else None, direction) >= bound or len(out) >= spec.finalists:
            break
        h = t.user_attrs.get("design_hash")
        sf = _num((t.user_attrs.get("metrics") or {}).get("min_safety_factor"))
        others = [v for k, v in constraints(t, spec).items() if k != "min_safety_factor"]
        if h in hashes or feasible(t, spec) or not (sf >= spec.required_sf) or not all(v <= 0 for v in others):
            continue
        hashes.add(h)
        out.append(t)
    return out


def _sort_key(v, direction: str) -> float:
    """Best first; an unknown value last."""
    if v is None or not math.isfinite(v):
        return math.inf
    return v if direction == "min" else -v


def _gain_metrics(spec: OptimizeSpec) -> list[tuple[str, str]]:
    out = dict(GAIN_METRICS)
    for k, d in spec.objectives:
        out.setdefault(k, d)
    return list(out.items())


def _clean(m: dict) -> dict:
    return {k: (float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None) for k, v in m.items()}


def _timings(trials, verify_s: float) -> dict:
    sums = {k: 0.0 for k in SECONDS}
    for t in trials:
        sec = _result(t).get("seconds") or {}
        for k in sums:
            sums[k] += _num(sec.get(k)) if math.isfinite(_num(sec.get(k))) else 0.0
    return {**{f"trials_{k}": v for k, v in sums.items()}, "verify_wall_s": verify_s}


def write_summary(out: Path, summary: dict) -> None:
    write_text(out / "finalists.json", json.dumps(summary, indent=2, default=str) + "\n")


def _write_tables(spec: OptimizeSpec, out: Path, rows: list[dict], summary: dict) -> None:
    cols = _columns(spec)
    write_csv(rows, out / "trials.csv", cols)
    key, direction = spec.objectives[0]
    front = sorted((r for r in rows if r["feasible"] and r["pareto_rank"] == 0),
                   key=lambda r: _sort_key(r[key], direction))
    write_csv(front, out / "pareto.csv", cols)
    fcols = (["rank", "kept", "trial", "enqueued", "design_hash"] + [d.name for d in spec.space]
             + ["screening_min_safety_factor", "converged_min_safety_factor", "sf_error_pct"]
             + [k for k in METRIC_COLUMNS if k != "min_safety_factor"]
             + [f"gain_{k}_pct" for k, _ in _gain_metrics(spec)] + ["reason", "loadcheck"])
    frows = []
    for e in summary["finalists"] + summary["dropped"]:
        conv = e.get("converged") or {}
        scr = e["screening"]
        r = {"rank": e.get("rank"), "kept": "rank" in e, "trial": e["trial"], "enqueued": e.get("enqueued") or "",
             "design_hash": e["design_hash"],
             **e["params"], "screening_min_safety_factor": scr.get("min_safety_factor"),
             "converged_min_safety_factor": conv.get("min_safety_factor"),
             "sf_error_pct": None if e.get("sf_error") is None else 100 * e["sf_error"],
             **{k: (conv or scr).get(k) for k in METRIC_COLUMNS if k != "min_safety_factor"},
             **{f"gain_{k}_pct": (e.get("gain_pct") or {}).get(k) for k, _ in _gain_metrics(spec)},
             "reason": e.get("reason", ""), "loadcheck": e.get("loadcheck", "")}
        frows.append({k: (math.nan if v is None else v) for k, v in r.items()})
    write_csv(frows, out / "finalists.csv", fcols)


# ----------------------------------------------------------------------------------------- figures
def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    return buf.getvalue()


def _front_metrics(spec: OptimizeSpec, trials) -> list[str]:
    names = list(dict.fromkeys([*FRONT_METRICS, *(k for k, _ in spec.objectives)]))
    have = []
    for k in names:
        if k in LABELS and any(math.isfinite(_num((t.user_attrs.get("metrics") or {}).get(k))) for t in trials):
            have.append(k)
    return have[:4]


def _write_plots(spec: OptimizeSpec, out: Path, trials, rank_of: dict, summary: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [t for t in trials if t.state.name == "COMPLETE"]
    names = _front_metrics(spec, done)
    pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1:]] or ([(names[0], None)] if names else [])
    if pairs:
        ncol = min(3, len(pairs))
        nrow = -(-len(pairs) // ncol)
        fig, axes = plt.subplots(nrow, ncol, figsize=(5.2 * ncol, 4.4 * nrow), squeeze=False)
        for ax, (a, b) in zip(axes.ravel(), pairs):
            _front_panel(ax, done, a, b, rank_of, summary, spec)
        for ax in axes.ravel()[len(pairs):]:
            ax.set_visible(False)
        handles, labels = axes.ravel()[0].get_legend_handles_labels()
        per_row = 3 if ncol == 1 else 5
        fig.legend(handles, labels, loc="lower center", ncol=min(per_row, len(labels)), fontsize=8, frameon=False)
        fig.suptitle(f"{spec.name}: {len(done)} trials ({summary['trials']['feasible']} feasible, "
                     f"{summary['fea_level']} FEA)", fontsize=10)
        rows_of_legend = -(-len(labels) // per_row)
        fig.tight_layout(rect=(0, 0.05 * rows_of_legend / nrow + 0.02, 1, 0.95))
        write_bytes(out / "plots" / "front.png", _png(fig))
    dirs = [d for _, d in spec.objectives]
    F = losses(np.array([t.values for t in done], float).reshape(len(done), len(dirs)), dirs)
    hv = hypervolume_history(F, np.array([feasible(t, spec) for t in done], bool))
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.step([t.number for t in done], hv, where="post", color="C0")
    ax.set_xlabel("trial number")
    ax.set_ylabel("hypervolume of the feasible front\n(ideal point 0, reference 1 = nadir + 10 % of the range)")
    ax.set_title(f"{spec.name}: " + " / ".join(f"{k} {d}" for k, d in spec.objectives), fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    write_bytes(out / "plots" / "hypervolume.png", _png(fig))


def _front_panel(ax, done, a: str, b: str | None, rank_of: dict, summary: dict, spec: OptimizeSpec) -> None:
    def val(t, k):
        return _num((t.user_attrs.get("metrics") or {}).get(k)) * LABELS[k][1]

    xs = np.array([val(t, a) for t in done])
    ys = np.array([val(t, b) for t in done]) if b else np.array([t.number for t in done], float)
    ok = np.array([feasible(t, spec) for t in done], bool)
    front = np.array([rank_of.get(t.number) == 0 for t in done], bool)
    ax.scatter(xs[~ok], ys[~ok], marker="x", color="0.6", s=22, label="infeasible")
    ax.scatter(xs[ok], ys[ok], marker="o", color="C0", s=22, label="feasible")
    ax.scatter(xs[front], ys[front], marker="o", facecolors="none", edgecolors="C3", s=90, lw=1.5,
               label="Pareto front (feasible)")
    if b:
        for e in summary["finalists"]:
            conv = e.get("converged") or e["screening"]
            sx, sy = e["screening"].get(a), e["screening"].get(b)
            cx, cy = conv.get(a), conv.get(b)
            if None in (sx, sy, cx, cy):
                continue
            sx, sy, cx, cy = sx * LABELS[a][1], sy * LABELS[b][1], cx * LABELS[a][1], cy * LABELS[b][1]
            ax.plot([sx, cx], [sy, cy], color="goldenrod", lw=0.8)
            ax.scatter([cx], [cy], marker="*", color="goldenrod", edgecolors="k", s=160, zorder=5,
                       label="finalist (converged)" if e["rank"] == 1 else None)
            ax.annotate(str(e["rank"]), (cx, cy), textcoords="offset points", xytext=(6, 4), fontsize=8)
        bm = (summary.get("baseline") or {}).get("metrics") or {}
        if bm.get(a) is not None and bm.get(b) is not None:
            ax.scatter([bm[a] * LABELS[a][1]], [bm[b] * LABELS[b][1]], marker="D", color="k", s=50, zorder=5,
                       label="baseline (converged)")
    ax.set_xlabel(LABELS[a][0])
    ax.set_ylabel(LABELS[b][0] if b else "trial number")
    ax.grid(alpha=0.3)

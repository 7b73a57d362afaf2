"""Design-sweep studies: TOML definitions, a resumable SQLite store, local / process / Dask execution.

Modules: ``spec`` (parse, validate and expand a study), ``store`` (results table, CSV, folder lock),
``worker`` (build a design, run a batch: what runs on a worker), ``runner`` (``run_study``,
``dry_run``), ``summary`` (aggregates and ranking), ``plots`` (figures), ``report``, ``cli``
(``kneedesign sweep`` and ``kneedesign report``).
"""

from kneedesign.lazy import lazy_exports

# Imported on first use: the runner and the worker pull in the build, numpy and the metrics, which made
# `import kneedesign.studies.cli` (the start of `kneedesign sweep` and `kneedesign report`) 1.07 s instead of
# 0.008 s (python -X importtime, min of 3, 2 shared cores under load 24).
__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "runner": ("SweepSummary", "deal_batches", "dry_run", "engine_case", "run_study"),
    "spec": ("Plan", "StudySpec", "expand", "load_study", "parse_study"),
    "store": ("RESULTS_DB", "ResultStore"),
    "summary": ("pareto_front", "ranking"),
    "worker": ("BatchResult", "BatchTask", "BuiltDesign", "build_one", "run_batch")})

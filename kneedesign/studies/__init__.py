"""Design-sweep studies: TOML definitions, a resumable SQLite store, local / process / Dask execution.

Modules: ``spec`` (parse, validate and expand a study), ``store`` (results table, CSV, folder lock),
``worker`` (build a design, run a batch: what runs on a worker), ``runner`` (``run_study``,
``dry_run``), ``summary`` (aggregates and ranking), ``plots`` (figures), ``report``, ``cli``
(``kneedesign sweep`` and ``kneedesign report``).
"""

from kneedesign.studies.runner import SweepSummary, deal_batches, dry_run, engine_case, run_study
from kneedesign.studies.spec import Plan, StudySpec, expand, load_study, parse_study
from kneedesign.studies.store import RESULTS_DB, ResultStore
from kneedesign.studies.summary import pareto_front, ranking
from kneedesign.studies.worker import BatchResult, BatchTask, BuiltDesign, build_one, run_batch

__all__ = ["BatchResult", "BatchTask", "BuiltDesign", "Plan", "RESULTS_DB", "ResultStore", "StudySpec", "SweepSummary",
           "build_one", "deal_batches", "dry_run", "engine_case", "expand", "load_study", "pareto_front", "parse_study",
           "ranking", "run_batch", "run_study"]

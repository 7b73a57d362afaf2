"""Design-sweep studies: TOML definitions, a resumable SQLite store, local / process / Dask execution.

Modules: ``spec`` (parse, validate and expand a study), ``store`` (results table, CSV, folder lock),
``worker`` (build a design, run a batch: what runs on a worker), ``runner`` (``run_study``,
``dry_run``), ``summary`` (aggregates and ranking), ``plots`` (figures), ``report``, ``cli``
(``kneedesign sweep`` and ``kneedesign report``). Nothing heavy is imported here.
"""

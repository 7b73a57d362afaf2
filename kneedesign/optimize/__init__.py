"""Design optimisation: constrained multi-objective search (Optuna) over the design parameters, with the
build, the load check (FEA) and the scenario engine in the loop.

Modules: ``spec`` (the study TOML), ``evaluate`` (one trial on a worker; the FEA-level seam),
``front`` (Pareto ranks and hypervolume), ``runner`` (ask/tell over a resumable SQLite store),
``report`` (verification, gains and the output files), ``cli`` (``kneedesign optimize``).
Public API: :func:`run_optimization`, :func:`load_spec`. Optuna is imported when a run starts.
"""

from kneedesign.optimize.runner import OptimizeSummary, run_optimization
from kneedesign.optimize.spec import OptimizeSpec, load_spec, parse_spec

__all__ = ["OptimizeSpec", "OptimizeSummary", "load_spec", "parse_spec", "run_optimization"]

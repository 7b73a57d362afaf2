"""Loads on the knee parts: joint-load logs, statics, recording in MuJoCo, and the FEA load check.

- :mod:`.logs`: :class:`LoadLog` and ``read_log`` / ``write_csv`` (CSV, NPZ, ROS 2 bags);
- :mod:`.statics`: contact forces from joint torques and back, per-part loads;
- :mod:`.record`: ``record_scenario`` / ``record_controlled`` (a MuJoCo run written as a load log);
- :mod:`.fea`: the linear tetrahedral FEA (``tet_mesh``, ``converge``, :class:`UnitStresses`);
- :mod:`.check`: ``check_design`` / ``run_loadcheck`` (bracket and shin against recorded loads and corner cases).
"""

from kneedesign.lazy import lazy_exports

TIME_BUDGET_S = 600.0
"""Default wall time of the bracket's mesh refinement per pass of the load check [s] (`check_design`, `kneedesign
loadcheck` and `build --loads`, an optimisation's converged checks): a guard, refinement stops where the peaks
settle. Here, not in `.check`, so that the command lines read it without importing the FEA."""

# Imported on first use: the FEA and the load check pull in scipy.sparse, trimesh and the knee solids, which
# made `import kneedesign.loads.cli` (the start of `kneedesign record` and `loadcheck`) 3.3 s instead of
# 0.12 s (min of 3 runs, 2 shared cores under load 16); `kneedesign.loads.logs` is read by `build --loads`
# before the build starts.
__getattr__, __dir__, __all__ = lazy_exports(__name__, {
    "check": ("STRESS_FIELD_FILE", "LoadCheckResult", "check_design", "check_max_elements", "check_time_budget",
              "corner_cases_path", "sharp_edge_note",
              "growing_note", "knee_setup", "read_stress_field", "run_loadcheck", "safe_name", "unconverged_note"),
    "logs": ("LoadLog", "read_log", "write_csv"),
    "record": ("record_controlled", "record_scenario"),
    "statics": ("contact_force_from_torque", "part_loads", "torque_from_contact_force")})

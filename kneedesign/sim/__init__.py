"""MuJoCo slope scenarios: postures, tilt table, randomisation, stability metrics per case.

Entry point for studies: :func:`kneedesign.sim.engine.run_cases` (see its module docstring).
Modules: ``engine`` (cases, rollout, scoring), ``contacts`` (ground contacts and forces),
``postures`` (stand / crawl / crouch), ``tilt`` (tilt table), ``randomize`` (seeded variation),
``figures`` (Fig. 6-like contact map), ``render`` (offscreen snapshot), ``cli``.
"""

from kneedesign.sim.engine import (Case, CaseResult, CaseSetup, Posture, Push, Trace, case_setups, gravity_vector,
                                   load_model, run_cases, score_rollouts)

__all__ = ["Case", "CaseResult", "CaseSetup", "Posture", "Push", "Trace", "case_setups", "gravity_vector", "load_model",
           "run_cases", "score_rollouts"]

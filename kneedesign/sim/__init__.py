"""MuJoCo scenarios: postures, tilt table, randomisation, terrain, closed-loop control, metrics per case.

Entry point for studies: :func:`kneedesign.sim.engine.run_cases` (see its module docstring).
Modules: ``engine`` (cases, rollout, scoring), ``contacts`` (ground contacts and forces),
``postures`` (stand / crawl / crouch), ``tilt`` (tilt table), ``randomize`` (seeded variation),
``control`` (Controller protocol, Observation, controller registry), ``closedloop`` (stepping one
control period at a time), ``policy`` (ONNX policies), ``commands`` (velocity commands), ``gait``
(gait metrics), ``terrain`` (heightfields) and ``ground`` (the engine's view of them), ``outputs``
(metrics.json, trace.npz), ``figures`` (Fig. 6-like contact map), ``render`` (snapshot, GIF), ``cli``.
"""

from kneedesign.sim.commands import CommandDraw
from kneedesign.sim.control import (CONTROLLERS, Controller, HoldController, Observation, SineController,
                                    make_controller, register_controller)
from kneedesign.sim.engine import (Case, CaseResult, CaseSetup, Posture, PreparedCases, Push, Trace, case_setups,
                                   gravity_vector, load_model, prepare_cases, run_cases, score_rollouts)

__all__ = ["CONTROLLERS", "Case", "CaseResult", "CaseSetup", "CommandDraw", "Controller", "HoldController",
           "Observation", "Posture", "PreparedCases", "Push", "SineController", "Trace", "case_setups",
           "gravity_vector", "load_model", "make_controller", "prepare_cases", "register_controller", "run_cases",
           "score_rollouts"]

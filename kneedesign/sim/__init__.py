"""MuJoCo scenarios: postures, tilt table, randomisation, terrain, closed-loop control, metrics per case.

Entry point for studies: :func:`kneedesign.sim.engine.run_cases` (see its module docstring).
Modules: ``engine`` (cases, rollout, scoring), ``contacts`` (ground contacts and forces),
``postures`` (stand / crawl / crouch), ``tilt`` (tilt table), ``randomize`` (seeded variation),
``control`` (Controller protocol, Observation, controller registry), ``closedloop`` (stepping one
control period at a time), ``policy`` (ONNX policies), ``commands`` (velocity commands), ``gait``
(gait metrics), ``terrain`` (heightfields) and ``ground`` (the engine's view of them), ``outputs``
(metrics.json, trace.npz), ``figures`` (Fig. 6-like contact map), ``render`` (snapshot, GIF), ``cli``.
"""

from kneedesign.sim.closedloop import Lanes, run_closed_loop
from kneedesign.sim.commands import CommandDraw
from kneedesign.sim.control import (CONTROLLERS, Controller, HoldController, Observation, SineController,
                                    controller_names, make_controller, register_controller)
from kneedesign.sim.engine import (Case, CaseResult, CaseSetup, Posture, PreparedCases, Push, Trace, case_setups,
                                   gravity_vector, load_model, observed_sensors, prepare_cases, run_cases,
                                   score_rollouts)
from kneedesign.sim.postures import crouch_q, load_postures, resting_posture
from kneedesign.sim.terrain import TERRAINS, make_terrain

__all__ = ["CONTROLLERS", "Case", "CaseResult", "CaseSetup", "CommandDraw", "Controller", "HoldController", "Lanes",
           "Observation", "Posture", "PreparedCases", "Push", "SineController", "TERRAINS", "Trace", "case_setups",
           "controller_names", "crouch_q", "gravity_vector", "load_model", "load_postures", "make_controller",
           "make_terrain", "observed_sensors", "prepare_cases", "register_controller", "resting_posture", "run_cases", "run_closed_loop",
           "score_rollouts"]

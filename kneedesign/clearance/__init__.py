"""Range-of-motion clearance: which knee parts collide when the KFE (and HFE) joints sweep.

- :mod:`.bodies`: collision bodies (exact FCL geometry + convex pieces that bound it).
- :mod:`.sweep`: the revolute sweep engine (culling, conservative advancement, bisection, clearance).
- :mod:`.robot`: the robot's collision scene (stock links and knee parts) at a joint configuration.
- :mod:`.report`: ``analyse`` / ``clearance_report`` (design.json ``clearance``) and ``clearance_check``.
"""

from kneedesign.clearance.bodies import Body, box_body, cylinder_body, mesh_body, sphere_body
from kneedesign.clearance.report import Analysis, analyse, clearance_check, clearance_report, report_of
from kneedesign.clearance.robot import fold_sign
from kneedesign.clearance.sweep import Clearance, FreeRange, RevoluteSweep, Tolerances

__all__ = ["Analysis", "Body", "Clearance", "FreeRange", "RevoluteSweep", "Tolerances", "analyse", "box_body",
           "clearance_check", "clearance_report", "cylinder_body", "fold_sign", "mesh_body", "report_of",
           "sphere_body"]

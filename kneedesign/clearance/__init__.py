"""Range-of-motion clearance: which knee parts collide when the KFE (and HFE) joints sweep.

- :mod:`.bodies`: collision bodies (exact FCL geometry + convex pieces that bound it).
- :mod:`.sweep`: the revolute sweep engine (culling, conservative advancement, bisection, clearance).
"""

from kneedesign.clearance.bodies import Body, box_body, cylinder_body, mesh_body, sphere_body
from kneedesign.clearance.sweep import Clearance, FreeRange, RevoluteSweep, Tolerances

__all__ = [
    "Body",
    "Clearance",
    "FreeRange",
    "RevoluteSweep",
    "Tolerances",
    "box_body",
    "cylinder_body",
    "mesh_body",
    "sphere_body",
]

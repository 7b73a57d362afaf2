"""kneedesign: co-design workbench for knee wheels on ANYmal C (Valsecchi et al., steep planetary terrain).

Public API here: the design (:class:`Design`, :func:`load_design`) and the version numbers. Each stage is a
subpackage with its own curated ``__all__`` (geometry, describe, decompose, clearance, loads, sim, gaits,
studies, optimize, export, report); ``kneedesign.build.build_design`` builds one design. Importing the
package sets nothing (MUJOCO_GL is chosen where rendering starts: kneedesign.offscreen).
"""

__version__ = "0.1.0"
MODEL_VERSION = "3"  # 3: stock KFE-to-foot vector (shin pitch), FOOT inertials; 2: faceted rim, hex hub bore

from kneedesign.params import Design, load_design  # noqa: E402  (params reads MODEL_VERSION above)

__all__ = ["MODEL_VERSION", "Design", "__version__", "load_design"]

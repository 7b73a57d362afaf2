"""kneedesign: co-design workbench for knee wheels on ANYmal C (Valsecchi et al., steep planetary terrain).

Public API here: :class:`Design` and :func:`load_design` (imported on first use) and the versions. Each stage is a
subpackage with its own curated ``__all__`` (geometry, describe, decompose, clearance, loads, sim, gaits,
studies, optimize, export, report); ``kneedesign.build.build_design`` builds one design. Importing the
package sets nothing (MUJOCO_GL is chosen where rendering starts: kneedesign.offscreen).
"""

__version__ = "0.1.0"
# 4: the arm-flange fillet's ball touches a rim facet (not the inscribed circle), its cove a sector;
# 3: stock KFE-to-foot vector (shin pitch), FOOT inertials; 2: faceted rim, hex hub bore
MODEL_VERSION = "4"

from kneedesign.lazy import lazy_exports  # noqa: E402

# The design API is imported on first use: importing kneedesign.params here made `import kneedesign` (which
# every `python -m kneedesign.…` child process pays) 0.61 s instead of 0.002 s (python -X importtime, min of
# 3, 2 shared cores under load 24).
__getattr__, __dir__, _lazy_all = lazy_exports(__name__, {"params": ("Design", "load_design")})
__all__ = sorted(["MODEL_VERSION", "__version__", *_lazy_all])

"""Collision decomposition of the knee parts: fitted sphere sets and convex pieces, with their quality.

Modules (imported on use, so the CLI starts fast):

- ``spheres``: ``fit_spheres(target, tread, SphereFitOptions)`` -> ``SphereSet`` (ring layouts for
  wheels, greedy cover otherwise);
- ``sphere_metrics``: ``sphere_set_metrics(centers, radii, target, tread)`` (coverage_1mm,
  tread_coverage_1mm, gap_p99_m, max_protrusion_m, excess_volume_ratio), independent of the fitter;
- ``hulls``: ``convex_decomposition(mesh, name, primitives, HullOptions)`` -> ``HullSet`` (exact pieces,
  CoACD in a child process as the fallback, cached);
- ``parts``: ``decompose_parts(parts, DecomposeOptions)`` -> per-part geometry and the design.json block;
- ``wiring``: ``write_knee_collision(...)``: hull STLs and xacro collision macros of a build;
- ``cli``: ``kneedesign decompose --part NAME [--spheres N | --max-error M]``.
"""

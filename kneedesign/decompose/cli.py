"""`kneedesign decompose --part NAME [--spheres N | --max-error M]`: the sphere count / error trade-off.

`kneedesign decompose --readme` prints the README's one-sentence summary of the design's decomposition.

Prints, for one knee part of a design, the quality of sphere sets over a range of budgets (each with
the smallest protrusion allowance that reaches the coverage target, capped at 2 % of the part size),
then the set asked for and the part's convex pieces.
"""

from __future__ import annotations

import argparse

from kneedesign.decompose.parts import (DecomposeOptions, decompose_assembly, decompose_part, fit_sphere_set,
                                       target_mesh, wheel_tread)
from kneedesign.decompose.spheres import SphereFitOptions
from kneedesign.decompose.summary import readme_sentence
from kneedesign.errors import ParameterError
from kneedesign.geometry.assembly import assemble
from kneedesign.geometry.parts import decomposed_parts, spec
from kneedesign.params import add_design_options, design_from_args

TABLE_COUNTS = (8, 12, 16, 24, 32, 48, 64, 96, 128)


def register(subparsers) -> None:
    """Add the `decompose` subcommand."""
    p = subparsers.add_parser(
        "decompose", help="sphere / convex-hull collision geometry of a knee part, with its trade-off table",
        description="Fit sphere sets to a knee part over a range of counts and print coverage, protrusion and "
                    "error; then the set for --spheres N or --max-error M, and the part's convex pieces.")
    add_design_options(p)
    what = p.add_mutually_exclusive_group(required=True)
    what.add_argument("--part", choices=decomposed_parts(), help="knee part")
    what.add_argument("--readme", action="store_true",
                      help="print the README's decomposition sentence for the design (every part, no table)")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--spheres", type=int, metavar="N", help="sphere budget of the chosen set (1..512)")
    group.add_argument("--max-error", type=float, metavar="M",
                       help="error target [m]: fewest spheres with gap (99th pct) and protrusion <= M")
    p.add_argument("--no-table", action="store_true", help="only the chosen set, not the trade-off table")
    p.set_defaults(func=cmd_decompose)


def _row(label: str, m: dict, allowance_m: float) -> str:
    tread = m["tread_coverage_1mm"]
    error = max(m["gap_p99_m"], m["max_protrusion_m"])
    return (f"{label:>8} {m['count']:>6d} {1e3 * allowance_m:>9.2f} {m['coverage_1mm']:>9.3f} "
            f"{'-' if tread is None else format(tread, '.3f'):>9} {1e3 * m['gap_p99_m']:>8.2f} "
            f"{1e3 * m['max_protrusion_m']:>10.2f} {m['excess_volume_ratio']:>8.3f} {1e3 * error:>9.2f}")


HEADER = (f"{'budget':>8} {'count':>6} {'allow_mm':>9} {'cov_1mm':>9} {'tread_1mm':>9} {'gap99_mm':>8} "
          f"{'protr_mm':>10} {'excess':>8} {'error_mm':>9}")


def cmd_decompose(args: argparse.Namespace) -> int:
    """Print the trade-off table of one part; returns the exit code."""
    if args.spheres is not None and not 1 <= args.spheres <= 512:
        raise ParameterError(f"--spheres {args.spheres}: valid range 1..512")
    asm = assemble(design_from_args(args))
    if args.readme:
        print(readme_sentence(decompose_assembly(asm)["report"]))
        return 0
    part = asm.parts[args.part]
    tread = wheel_tread(part) if spec(args.part).contact else None
    target = target_mesh(part)
    size_m = 2.0 * tread.radius_m if tread else float(max(target.extents))
    cap_m = 0.02 * size_m
    print(f"{args.part}: target {'convex hull' if target is not part.mesh else 'own mesh'}, "
          f"protrusion cap {1e3 * cap_m:.2f} mm, coverage target 0.99 within 1 mm"
          + (f" of the tread (>= 0.85 R, R = {tread.radius_m:.4f} m)" if tread else ""))
    print(HEADER)
    if not args.no_table:
        for n in TABLE_COUNTS:
            spheres, metrics = fit_sphere_set(target, tread, SphereFitOptions(max_count=n, max_protrusion_m=cap_m),
                                              True)
            print(_row(str(n), metrics, spheres.protrusion_allowance_m))
    if args.max_error is not None:
        fit = SphereFitOptions(max_count=512, max_error_m=args.max_error)
        budget, label = "512", f"fewest spheres with error <= {1e3 * args.max_error:g} mm"
    else:
        n = args.spheres or DecomposeOptions().max_spheres(args.part)
        fit = SphereFitOptions(max_count=n, max_protrusion_m=cap_m)
        budget, label = str(n), "--spheres" if args.spheres else "build default"
    spheres, metrics = fit_sphere_set(target, tread, fit, True)
    print(_row(budget, metrics, spheres.protrusion_allowance_m) + f"   <- {label} ({spheres.method})")
    hulls = decompose_part(part).hulls.report()
    print(f"hulls: {hulls['count']} pieces ({hulls['method']}), max {hulls['max_vertices']} vertices, "
          f"excess volume {hulls['excess_volume_ratio']:.3f} (target {hulls['excess_target']:g})")
    return 0

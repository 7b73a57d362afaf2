"""`kneedesign rom`: KFE range-of-motion table (angle, clearance, closest pair) and an optional plot."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from kneedesign.clearance.report import analyse, kfe_profile, report_of
from kneedesign.errors import ParameterError
from kneedesign.fsutil import check_out_path, replacing
from kneedesign.params import add_design_options, design_from_args


def register(subparsers) -> None:
    """Add the `rom` subcommand."""
    p = subparsers.add_parser(
        "rom", help="knee range of motion: clearance of the knee parts against thigh, hip, base, other legs",
        description="Sweep every KFE with the other joints at zero (front-leg sign convention, hind legs "
                    "mirrored) and print angle, smallest clearance and closest pair; then the free range, "
                    "the required range, mounting pairs, the HFE sweep in the crawl pose and the pose checks.")
    add_design_options(p)
    p.add_argument("--step-deg", type=float, default=10.0, metavar="DEG",
                   help="table step [deg], valid (0, 90] (default 10)")
    p.add_argument("--plot", type=Path, metavar="FILE.png", help="write clearance against KFE angle")
    p.add_argument("--json", action="store_true", help="print the design.json clearance section instead")
    p.add_argument("--strict", action="store_true", help="exit 3 when the free range misses the required range")
    p.set_defaults(func=cmd_rom)


def cmd_rom(args) -> int:
    if not (0.0 < args.step_deg <= 90.0):
        raise ParameterError(f"--step-deg={args.step_deg:g} is out of range: valid (0, 90] deg")
    if args.plot is not None and args.plot.suffix.lower() != ".png":
        raise ParameterError(f"--plot {args.plot}: the file name must end in .png")
    design = design_from_args(args)
    if args.plot is not None:
        check_out_path(args.plot, "--plot", kind="file")
    an = analyse(design)
    rep = report_of(an)
    n = int(round(360.0 / args.step_deg))
    angles = np.linspace(-math.pi, math.pi, n + 1)
    prof = kfe_profile(an, angles)
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        _print(rep, prof)
    if args.plot is not None:
        fine = kfe_profile(an, np.linspace(-math.pi, math.pi, 181)) if args.step_deg > 2.0 else prof
        write_plot(args.plot, rep, fine, title=f"{design.robot_name} ({design.preset}, tilt {design.shin_tilt_deg:g} deg)")
    return 3 if args.strict and not rep["full_rom"] else 0


def _deg_range(r) -> str:
    return f"[{math.degrees(r[0]):.1f}, {math.degrees(r[1]):.1f}] deg"


def _pair_text(p) -> str:
    return " - ".join(p) if p else "-"


def _print(rep: dict, prof) -> None:
    from rich.console import Console
    from rich.table import Table

    c = Console()
    t = Table(title="KFE sweep, other joints at zero (front-leg convention; smallest over the 4 legs)")
    for col in ("KFE [deg]", "KFE [rad]", "clearance [mm]", "closest pair"):
        t.add_column(col, justify="right" if col != "closest pair" else "left")
    lo, hi = rep["kfe_free_range_rad"]
    for cl in prof:
        inside = lo <= cl.angle_rad <= hi
        mm = f"{cl.distance_m * 1000:.1f}" if cl.distance_m > 0 else "[red]collision[/]"
        t.add_row(f"{math.degrees(cl.angle_rad):.1f}", f"{cl.angle_rad:+.3f}", mm if inside or cl.distance_m == 0
                  else f"{mm} (outside free range)", _pair_text(cl.pair))
    c.print(t)
    lim = rep["kfe_free_range_limited_by"]
    c.print(f"free KFE range {_deg_range(rep['kfe_free_range_rad'])}  (stops: {_pair_text(lim[0])} | "
            f"{_pair_text(lim[1])}); required {_deg_range(rep['kfe_required_range_rad'])}; "
            f"full ROM: {'[green]yes[/]' if rep['full_rom'] else '[red]NO[/]'}")
    c.print(f"min clearance over the required range {rep['min_clearance_m'] * 1000:.1f} mm "
            f"({_pair_text(rep['closest_pair'])})")
    c.print("mounting pairs (excluded): " + ", ".join(_pair_text(p) for p in rep["mounting_pairs"]))
    if rep["nominal_collisions"]:
        c.print("[red]collisions at the stand pose:[/] " + ", ".join(_pair_text(p) for p in rep["nominal_collisions"]))
    h = rep["hfe"]
    if h["available"]:
        c.print(f"HFE in the crawl pose: free {_deg_range(h['free_range_rad'])} about "
                f"{math.degrees(h['nominal_rad']):.1f} deg (stops: {_pair_text(h['limited_by'][0])} | "
                f"{_pair_text(h['limited_by'][1])}); clearance at crawl {h['clearance_at_nominal_m'] * 1000:.1f} mm "
                f"({_pair_text(h['closest_pair'])})")
    else:
        c.print(f"HFE sweep skipped: {h.get('reason')}")
    for name, pc in rep["poses"].items():
        if pc is None:
            continue
        state = ("[red]collides: " + ", ".join(_pair_text(p) for p in pc["collisions"]) + "[/]"
                 if pc["collisions"] else "no collision")
        c.print(f"pose {name}: {state}; min clearance {pc['min_clearance_m'] * 1000:.1f} mm "
                f"({_pair_text(pc['closest_pair'])})")


def write_plot(path: Path, rep: dict, prof, title: str = "") -> None:
    """Clearance [mm] against KFE angle [deg] with the free and required ranges; PNG written atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    q = np.degrees([c.angle_rad for c in prof])
    d = np.array([c.distance_m for c in prof]) * 1000
    fig, ax = plt.subplots(figsize=(8, 4.2), dpi=120)
    rlo, rhi = np.degrees(rep["kfe_required_range_rad"])
    ax.axvspan(rlo, rhi, color="tab:blue", alpha=0.08, label="required range")
    ax.plot(q, d, color="black", lw=1.4, label="smallest clearance (4 legs)")
    hit = d <= 0
    step = (q[1] - q[0]) / 2 if len(q) > 1 else 0.5
    for k, x in enumerate(q[hit]):
        ax.axvspan(x - step, x + step, color="tab:red", alpha=0.35, lw=0, label="collision" if k == 0 else None)
    for k, x in enumerate(np.degrees(rep["kfe_free_range_rad"])):
        ax.axvline(x, color="tab:red", ls="--", lw=1, label="free-range end" if k == 0 else None)
    for name, colour in (("stand", "tab:green"), ("crawl", "tab:orange")):
        qp = rep["kfe_poses_rad"].get(name)
        if qp is not None:
            ax.axvline(math.degrees(qp), color=colour, lw=1.2, label=name)
    ax.set_xlabel("KFE angle [deg] (front-leg convention)")
    ax.set_ylabel("clearance [mm]")
    ax.set_xlim(-180, 180)
    ax.set_ylim(bottom=-1)
    ax.set_title(title or "knee range of motion")
    ax.legend(loc="lower center", ncol=3, fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def save_figure(fig, path: Path) -> None:
    """Save a matplotlib figure as PNG atomically (fsutil.replacing)."""
    with replacing(Path(path)) as tmp:
        fig.savefig(tmp, format="png")

"""`kneedesign export`: files for legged_gym, Isaac Lab, MuJoCo (Menagerie / Playground), mjlab and 3D printing.

Imports stay light here: the target modules load only when the command runs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..params import add_design_options, design_from_args
from .common import export_design

TARGET_HELP = {
    "legged_gym": "URDF + meshes under resources/robots/<name>/, a LeggedRobotCfg config, README",
    "isaaclab": "URDF + meshes, an Isaac Lab ArticulationCfg with contact-sensor regexes, README",
    "mjcf": "Menagerie-style <name>/<name>.xml, scene.xml, assets/, and the _mjx variant",
    "mjlab": "mjlab 1.6 package: robot XML, constants, velocity tasks (GIIM reward), train.py, policy_spec",
    "stl": "print-ready STL (mm, oriented, watertight) of the printed parts and bom.md",
}


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "export", help="export a design for legged_gym, Isaac Lab, MuJoCo or 3D printing",
        description="Build the design and write one export into DIR (atomically: nothing is written on failure).",
        epilog="targets:\n" + "\n".join(f"  {k:11s} {v}" for k, v in TARGET_HELP.items()),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--target", required=True, choices=tuple(TARGET_HELP), help="what to export")
    add_design_options(p)
    p.add_argument("--out", type=Path, required=True, metavar="DIR", help="export folder (absent or empty)")
    p.add_argument("--force", action="store_true", help="replace a non-empty DIR as a whole")
    p.add_argument("--name", metavar="NAME", help="robot name in the export (default anymal_c_knee / anymal_c)")
    p.add_argument("--collision", choices=("spheres", "hulls"), default=None,
                   help="mjlab only: knee parts as the training URDF's spheres (default) or the build's hulls")
    p.add_argument("--quiet", action="store_true", help="no progress and no summary")
    p.set_defaults(func=cmd_export)


def cmd_export(args) -> int:
    d = design_from_args(args)
    res = export_design(d, args.target, args.out, force=args.force, name=args.name, progress=not args.quiet,
                        collision=args.collision)
    if not args.quiet:
        sys.stdout.write(f"{args.target} export of {res.manifest['robot']} (design {d.hash[:8]}) -> {res.out_dir}\n")
        for f in res.files:
            sys.stdout.write(f"  {f}\n")
    return 0

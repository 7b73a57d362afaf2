"""`kneedesign` command line: build, params, and the subcommands of each pipeline stage.

Exit codes: 0 ok, 2 bad input (one line, no traceback, nothing written), 3 a failed design check
under --strict (or a failed load check).
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from pathlib import Path

from . import __version__, loads
from .errors import KneedesignError, ParameterError
from .fsutil import check_out_path
from .params import PARAMS, add_design_options, defaults, design_from_args, preset_names, range_text

#: Stage modules that add their own subcommands through `register(subparsers)`, by command name.
#: Only the module of the command asked for is imported; --help imports all. Measured (min of 3 runs, 2 shared
#: cores under load 16): `kneedesign params` starts in 0.6 s, `kneedesign --help` in 6.0 s.
STAGE_CLIS = {
    "decompose": "kneedesign.decompose.cli",
    "rom": "kneedesign.clearance.cli",
    "simulate": "kneedesign.sim.cli",
    "tilt-table": "kneedesign.sim.cli",
    "loadcheck": "kneedesign.loads.cli",
    "record": "kneedesign.loads.cli",
    "sweep": "kneedesign.studies.cli",
    "optimize": "kneedesign.optimize.cli",
    "report": "kneedesign.studies.cli",
    "export": "kneedesign.export.cli",
}


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line and exit 2, like every other bad input
        sys.stderr.write(f"error: {message} (see `{self.prog} --help`)\n")
        raise SystemExit(2)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser; with `command` given, only that command's stage module is imported."""
    p = _Parser(prog="kneedesign", description=(
        "Co-design workbench for knee wheels on ANYmal C (Valsecchi et al., 'Towards legged locomotion "
        "on steep planetary terrain'): parametric parts, robot description, checks, studies, exports."))
    p.add_argument("--version", action="version", version=f"kneedesign {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True

    b = sub.add_parser("build", help="build parts, URDF, MJCF and the design report",
                       description="Build one design: STL parts, URDF (xacro), MJCF + scene, design.json, images.")
    add_design_options(b)
    b.add_argument("--out", type=Path, metavar="DIR",
                   help="output folder (default build/<preset>-<hash8>/): absent, empty or a previous build")
    b.add_argument("--force", action="store_true",
                   help="build into a non-empty folder that is no build output, and replace the previous build's "
                        "files even if changed; files the build did not write are always kept")
    b.add_argument("--strict", action="store_true", help="exit 3 when a design check fails")
    b.add_argument("--no-render", action="store_true", help="skip the PNG pictures")
    b.add_argument("--no-cache", action="store_true", help="rebuild even if the design is cached")
    b.add_argument("--loads", type=Path, metavar="FILE",
                   help="with --strict: also run the load check on this joint-load log")
    b.add_argument("--time-budget", type=float, default=loads.TIME_BUDGET_S, metavar="S",
                   help="with --loads: the load check's refinement budget per pass [s], as `kneedesign loadcheck "
                        f"--time-budget` (default {loads.TIME_BUDGET_S:g})")
    b.add_argument("--max-elements", type=int, default=None, metavar="N",
                   help="with --loads: the load check's element cap per part, as `kneedesign loadcheck "
                        "--max-elements`")
    b.add_argument("--quiet", action="store_true", help="no progress and no summary")
    b.set_defaults(func=cmd_build)

    pr = sub.add_parser("params", help="list every parameter with unit, default and valid range")
    pr.add_argument("--json", action="store_true", help="machine-readable output")
    pr.add_argument("--markdown", action="store_true", help="a Markdown table (the README's)")
    pr.set_defaults(func=cmd_params)

    mods = [STAGE_CLIS[command]] if command in STAGE_CLIS else (
        [] if command in ("build", "params") else list(dict.fromkeys(STAGE_CLIS.values())))
    for mod in mods:
        try:
            m = importlib.import_module(mod)
        except ModuleNotFoundError as e:
            if e.name != mod:
                raise
            continue
        m.register(sub)
    return p


def cmd_params(args) -> int:
    d = defaults()
    rows = [(name, f.metadata["unit"], d[name], range_text(name), f.metadata["doc"]) for name, f in PARAMS.items()]
    if args.json:
        print(json.dumps([dict(name=r[0], unit=r[1], default=r[2], range=r[3], doc=r[4]) for r in rows], indent=1))
        return 0
    if args.markdown:
        print(params_markdown())
        return 0
    from rich.console import Console  # here, not at the top: see _summary
    from rich.table import Table

    t = Table(title=f"kneedesign parameters (presets: {', '.join(preset_names())})")
    for col in ("name", "unit", "default", "valid", "meaning"):
        t.add_column(col)
    for r in rows:
        t.add_row(r[0], r[1], f"{r[2]}", r[3], r[4])
    Console(width=160).print(t)
    return 0


def params_markdown() -> str:
    d = defaults()
    lines = ["| parameter | unit | default | valid | meaning |", "| --- | --- | --- | --- | --- |"]
    for name, f in PARAMS.items():
        lines.append(f"| `{name}` | {f.metadata['unit']} | {d[name]} | {range_text(name)} | {f.metadata['doc']} |")
    return "\n".join(lines)


def cmd_build(args) -> int:
    # lazy: the build pipeline pulls in trimesh, manifold3d, fcl and scipy: +4.1 s on `kneedesign build --help`
    # (min of 3, load 18)
    from .build import build_design, default_out_dir

    d = design_from_args(args)
    check_out_path(args.out if args.out is not None else default_out_dir(d), "--out", replaced=True)
    log = None
    if args.loads is not None:  # read (and so validate) the log before anything is built
        from .loads.logs import read_log  # lazy: numpy, see _summary

        if not d.knee:
            raise ParameterError(f"--loads {args.loads}: knee=false, the stock ANYmal C has no knee parts to check")
        log = read_log(args.loads)
        loads.check_time_budget(args.time_budget)
    cap = {} if args.max_elements is None else {"max_elements": loads.check_max_elements(args.max_elements)}
    t0 = time.perf_counter()
    res = build_design(d, args.out, progress=not args.quiet, render=not args.no_render,
                       use_cache=not args.no_cache, force=args.force)
    dt = time.perf_counter() - t0
    failed = res.failed_checks
    if args.strict and args.loads is not None:
        lc = loads.run_loadcheck(d, args.loads, res.out_dir, 2.0, log=log, time_budget_s=args.time_budget, **cap)
        if not lc["pass"]:
            failed = failed + [{"name": "loadcheck", "detail": f"min safety factor {lc['min_safety_factor']:.2f}"}]
    if not args.quiet:
        _summary(res, dt)
    if failed:
        for c in failed:
            sys.stderr.write(f"check failed: {c['name']}: {c['detail']}\n")
        if args.strict:
            return 3
    return 0


def _summary(res, dt: float) -> None:
    # rich and numpy (through the load log reader) are imported where used: at the top they made
    # `import kneedesign.cli` 0.81 s instead of 0.24 s (python -X importtime, 2 shared cores under load 20)
    from rich.console import Console

    c = Console(stderr=False)
    m, poses = res.mass, res.poses
    crawl = f"{poses.crawl.cog_height_m:.3f}" if poses.crawl is not None else "n/a"
    c.print(f"[bold]{res.robot}[/] ({res.preset}, hash {res.hash[:8]}) -> {res.out_dir}"
            f"  [{'cache' if res.from_cache else 'built'} in {dt:.2f} s]")
    c.print(f"  mass {m.total_kg:.3f} kg ({m.added_kg:+.3f} kg vs stock); "
            f"CoG height stand {poses.stand.cog_height_m:.3f} m, crawl {crawl} m")
    for name, p in m.parts.items():
        c.print(f"  {name:13s} {p.mass_kg * 1000:8.1f} g  {p.material or 'stock part'}")
    for chk in res.checks:
        c.print(f"  check {chk.name}: {'ok' if chk.passed else '[red]FAILED[/]'} ({chk.detail})")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(command)
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KneedesignError as e:
        sys.stderr.write(f"error: {e}\n")
        return e.exit_code
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130


if __name__ == "__main__":
    sys.exit(main())

"""Cold and warm wall-clock times of `kneedesign build --tilt 7` (with the collision decomposition).

cold: a fresh, empty $KNEEDESIGN_CACHE (parts, decomposition, URDF, poses, clearance, MJCF, images);
warm: the same command again with that cache (the finished build is copied from the cache);
rebuild: `--no-cache` with the decomposition cache warm (everything but the decomposition recomputed).
Goals on the 2-core reference machine: cold <= 10 s, warm <= 1.5 s. After a discarded warm-up (one of
each), every arm repeats its build until it has lasted --min-arm-s (10 s) and --min-runs builds (a cold
build in a fresh cache each time); prints per build the wall-clock seconds and the child's CPU seconds
(which load from other jobs does not inflate), their spread, and the machine's load. Asserts nothing.

    python benchmarks/build_time.py [--min-runs 3] [--min-arm-s 10] [--no-render]
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchlib import add_arm_args, arm, check_arm_args, count, load_line, spread


def _run(args: list[str], cache: Path, out: Path) -> tuple[float, float]:
    """(wall-clock, CPU) seconds of one build in a child process; CPU time ignores other jobs' load."""
    env = dict(os.environ, KNEEDESIGN_CACHE=str(cache))
    cmd = [sys.executable, "-m", "kneedesign.cli", "build", "--tilt", "7", "--out", str(out), "--quiet", *args]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--min-runs", type=int, default=3, help="builds per arm at the least (default 3)")
    parser.add_argument("--no-render", action="store_true", help="pass --no-render to the build")
    add_arm_args(parser)
    opts = parser.parse_args()
    check_arm_args(parser, opts)
    if opts.min_runs < 1:
        parser.error(f"--min-runs={opts.min_runs}: valid range >= 1")
    extra = ["--no-render"] if opts.no_render else []
    print(load_line(), flush=True)
    with tempfile.TemporaryDirectory(prefix="kd-bench-") as tmp:
        fresh = iter(Path(tmp) / f"c{k}" for k in itertools.count())
        cache, out = next(fresh), Path(tmp) / "out"
        cold, warm, rebuild = (_run(extra, cache, out), _run(extra, cache, out),
                               _run(extra + ["--no-cache"], cache, out))
        print("warm-up (discarded): " + "   ".join(f"{name} {w:6.2f} s (cpu {c:5.2f} s)" for name, (w, c) in
                                                 (("cold", cold), ("warm", warm), ("rebuild", rebuild))), flush=True)

        def cold_build():
            nonlocal cache
            shutil.rmtree(cache, ignore_errors=True)
            cache = next(fresh)  # a fresh, empty cache for every cold build
            return (1, *_run(extra, cache, out))

        arms = {"cold": cold_build, "warm": lambda: (1, *_run(extra, cache, out)),
                "rebuild, decomposition cached": lambda: (1, *_run(extra + ["--no-cache"], cache, out))}
        timed = {}
        for name, fn in arms.items():  # warm and rebuild use the last cold build's cache
            timed[name] = arm(fn, opts.min_arm_s, opts.min_runs)
            a = timed[name]
            print(f"{name}: {count(len(a.passes), 'build')} in {a.wall_s:.1f} s: wall {spread(a.walls(), '{:.2f}', ' s')}; "
                  f"cpu {spread(a.cpus(), '{:.2f}', ' s')}", flush=True)
        block = json.loads((out / "design.json").read_text()).get("decomposition", {})
    med = {k: statistics.median(a.walls()) for k, a in timed.items()}
    best = {k: min(a.walls()) for k, a in timed.items()}
    cpu = {k: statistics.median(a.cpus()) for k, a in timed.items()}
    c, w, r = "cold", "warm", "rebuild, decomposition cached"
    print(f"median (best): cold {med[c]:.2f} s ({best[c]:.2f}; goal 10; cpu {cpu[c]:.2f} s), warm {med[w]:.2f} s "
          f"({best[w]:.2f}; goal 1.5), rebuild {med[r]:.2f} s ({best[r]:.2f}; cpu {cpu[r]:.2f} s); decomposition: "
          + ", ".join(f"{p} {block[p]['spheres']['count']} spheres / {block[p]['hulls']['count']} hulls"
                      for p in block if isinstance(block[p], dict)))
    print(load_line())
    return 0


if __name__ == "__main__":
    sys.exit(main())

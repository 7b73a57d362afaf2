"""Cold and warm wall-clock times of `kneedesign build --tilt 7` (with the collision decomposition).

cold: a fresh, empty $KNEEDESIGN_CACHE (parts, decomposition, URDF, poses, clearance, MJCF, images);
warm: the same command again with that cache (the finished build is copied from the cache);
rebuild: `--no-cache` with the decomposition cache warm (everything but the decomposition recomputed).
Goals on the 2-core reference machine: cold <= 10 s, warm <= 1.5 s. Prints wall-clock seconds and the
child's CPU seconds (which load from other jobs does not inflate). Asserts nothing.

    python benchmarks/build_time.py [--repeat N] [--no-render]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path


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
    parser.add_argument("--repeat", type=int, default=2, help="cold/warm pairs to run (default 2)")
    parser.add_argument("--no-render", action="store_true", help="pass --no-render to the build")
    opts = parser.parse_args()
    extra = ["--no-render"] if opts.no_render else []
    rows = []
    for _ in range(opts.repeat):
        with tempfile.TemporaryDirectory(prefix="kd-bench-") as tmp:
            cache, out = Path(tmp) / "cache", Path(tmp) / "out"
            cold = _run(extra, cache, out)
            warm = _run(extra, cache, out)
            rebuild = _run(extra + ["--no-cache"], cache, out)
            block = json.loads((out / "design.json").read_text()).get("decomposition", {})
        rows.append((cold, warm, rebuild))
        print("   ".join(f"{name} {w:6.2f} s (cpu {c:5.2f} s)" for name, (w, c) in
                         (("cold", cold), ("warm", warm), ("rebuild, decomposition cached", rebuild))))
    best = [min(r[i][0] for r in rows) for i in range(3)]
    cpu = [min(r[i][1] for r in rows) for i in range(3)]
    print(f"best of {len(rows)}: cold {best[0]:.2f} s (goal 10; cpu {cpu[0]:.2f} s), warm {best[1]:.2f} s "
          f"(goal 1.5), rebuild {best[2]:.2f} s (cpu {cpu[2]:.2f} s); decomposition: "
          + ", ".join(f"{p} {block[p]['spheres']['count']} spheres / {block[p]['hulls']['count']} hulls"
                      for p in ("knee_wheel", "knee_bracket", "shin") if p in block))
    return 0


if __name__ == "__main__":
    sys.exit(main())

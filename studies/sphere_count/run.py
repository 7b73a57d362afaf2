"""Sphere count study: knee-wheel sphere-set quality and MuJoCo step rate against the sphere count.

For the default design (`paper` preset, 7 deg tilt):
1. fit the wheel's contact envelope (its convex hull) with budgets of 8..128 spheres, twice: with the
   build's objective (smallest protrusion allowance, capped at 2 % of the diameter, that reaches 99 %
   tread coverage within 1 mm) and with a fixed 1 mm allowance (best coverage);
2. build the robot once, then make MJCF variants by editing its MjSpec: knee parts as spheres (wheel
   with each budget, bracket and shin with the build's default sphere sets), as the exact convex hulls
   of the build, and as the raw part meshes (MuJoCo collides with each mesh's convex hull);
3. time a single-threaded `mj_step` loop of each variant held in its crawl keyframe (knees and feet on
   the floor) in CPU time of this process, interleaving the variants in rounds (best round kept) so
   that load from other processes hits all alike.

Writes studies/sphere_count/sphere_count.png and runs/sphere_count/results.json.

    python studies/sphere_count/run.py [--steps 2000] [--rounds 3]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from kneedesign.names import LEGS
from kneedesign.geometry.parts import decomposed_parts
from kneedesign.geometry.parts import WHEEL_PART
from kneedesign.geometry.parts import spec as part_spec

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
COUNTS = (8, 12, 16, 24, 32, 48, 64, 96, 128)
KNEE_PARTS = decomposed_parts()


def fit_table(parts) -> dict:
    """Sphere sets and metrics per budget, for both objectives (wheel in the shank frame)."""
    from kneedesign.decompose.parts import fit_sphere_set, target_mesh, wheel_tread
    from kneedesign.decompose.spheres import SphereFitOptions

    wheel = parts[WHEEL_PART]
    tread = wheel_tread(wheel)
    target = target_mesh(wheel)
    cap_m = 0.02 * 2.0 * tread.radius_m
    rows = {"min_allowance": [], "fixed_1mm": []}
    for n in COUNTS:
        for label, fit in (("min_allowance", SphereFitOptions(max_count=n, max_protrusion_m=cap_m)),
                           ("fixed_1mm", SphereFitOptions(max_count=n, protrusion_m=0.001))):
            start = time.perf_counter()
            spheres, metrics = fit_sphere_set(target, tread, fit, True)
            rows[label].append({"budget": n, **metrics, "allowance_m": spheres.protrusion_allowance_m,
                                "fit_s": time.perf_counter() - start,
                                "centers_m": spheres.centers_m.tolist(), "radii_m": spheres.radii_m.tolist()})
    return rows


def _collision_attrs(geom) -> dict:
    return {k: getattr(geom, k) for k in ("classname", "group", "contype", "conaffinity", "condim", "friction",
                                          "solref", "solimp", "margin", "gap", "priority", "rgba")}


def _apply(geom, attrs: dict) -> None:
    for k, v in attrs.items():
        setattr(geom, k, v)


def variant_spec(scene: Path, kind: str, spheres: dict | None = None):
    """MjSpec of the built scene with the knee collision geometry replaced.

    kind: "hulls" (as built), "mesh" (part meshes) or "spheres" (``spheres``: part -> (centers, radii)
    in the left leg's link frames: wheel frame for the wheel, shank frame for bracket and shin).
    """
    import mujoco

    spec = mujoco.MjSpec.from_file(str(scene))
    if kind == "hulls":
        return spec
    knee_hulls = [g for g in spec.geoms if g.name and "_hull_" in g.name
                  and any(f"_{p}_hull_" in g.name for p in KNEE_PARTS)]
    attrs = _collision_attrs(knee_hulls[0])
    for g in knee_hulls:
        spec.delete(g)
    for leg in LEGS:
        sy = 1.0 if leg[0] == "L" else -1.0
        for part in KNEE_PARTS:
            body = spec.body(f"{leg}_{part_spec(part).link}")
            if kind == "mesh":
                visual = spec.geom(f"{leg}_{part}_visual")
                g = body.add_geom(name=f"{leg}_{part}_mesh", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=visual.meshname)
                g.pos, g.quat = visual.pos.copy(), visual.quat.copy()
                _apply(g, attrs)
                continue
            centers, radii = spheres[part]
            for k, (c, r) in enumerate(zip(centers, radii)):
                g = body.add_geom(name=f"{leg}_{part}_sphere_{k}", type=mujoco.mjtGeom.mjGEOM_SPHERE,
                                  size=[float(r), 0.0, 0.0], pos=[sy * c[0], sy * c[1], c[2]])
                _apply(g, attrs)
    return spec


def step_rate(model, steps: int) -> tuple[float, float]:
    """(steps per second, mean contact count) of a single-threaded mj_step loop from the crawl keyframe."""
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("crawl").id)
    for _ in range(300):  # settle onto the floor first
        mujoco.mj_step(model, data)
    ncon = 0
    start = time.process_time()  # CPU time of this process: load from other processes does not count
    for _ in range(steps):
        mujoco.mj_step(model, data)
        ncon += data.ncon
    elapsed = time.process_time() - start
    return steps / elapsed, ncon / steps


def main() -> int:
    parser = argparse.ArgumentParser(description="sphere count study")
    parser.add_argument("--steps", type=int, default=2000, help="timed steps per variant and round")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved timing rounds (best is kept)")
    opts = parser.parse_args()

    from kneedesign.build import build_design
    from kneedesign.decompose.parts import DecomposeOptions, decompose_parts
    from kneedesign.geometry.assembly import assemble
    from kneedesign.params import load_design

    design = load_design("paper", None, {"shin_tilt_deg": 7.0})
    asm = assemble(design)  # the build below reuses it
    parts = dict(asm.parts)
    wheel_center = asm.wheel_center_m
    table = fit_table(parts)
    defaults = decompose_parts(parts, DecomposeOptions())["parts"]

    import mujoco

    results = {"counts": list(COUNTS), "fits": table, "rates": {}}
    with tempfile.TemporaryDirectory(prefix="kd-sphere-study-") as tmp:
        built = build_design(design, Path(tmp) / "out", progress=False, render=False, use_cache=False)
        scene = built.out_dir / built.files.scene
        models = {"hulls": variant_spec(scene, "hulls").compile(), "mesh": variant_spec(scene, "mesh").compile()}
        for row in table["min_allowance"]:
            spheres = {p: (defaults[p].spheres.centers_m, defaults[p].spheres.radii_m) for p in KNEE_PARTS}
            spheres[WHEEL_PART] = (np.asarray(row["centers_m"]) - wheel_center, np.asarray(row["radii_m"]))
            models[f"spheres_{row['budget']}"] = variant_spec(scene, "spheres", spheres).compile()
        best = {name: (0.0, 0.0) for name in models}
        for _ in range(opts.rounds):
            for name, model in models.items():
                rate, ncon = step_rate(model, opts.steps)
                if rate > best[name][0]:
                    best[name] = (rate, ncon)
        results["rates"] = {name: {"steps_per_s": r, "mean_contacts": c, "ngeom": int(models[name].ngeom)}
                            for name, (r, c) in best.items()}
    out = ROOT / "runs" / "sphere_count"
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_text(json.dumps(results, indent=1) + "\n")
    plot(results, HERE / "sphere_count.png")
    for name, r in results["rates"].items():
        print(f"{name:>12}: {r['steps_per_s']:8.0f} steps/s, {r['mean_contacts']:5.1f} contacts, {r['ngeom']} geoms")
    for row in table["min_allowance"]:
        print(f"budget {row['budget']:>3}: {row['count']:>3} spheres, tread coverage {row['tread_coverage_1mm']:.3f}, "
              f"protrusion {1e3 * row['max_protrusion_m']:.2f} mm, excess {row['excess_volume_ratio']:.3f}")
    return 0


def plot(results: dict, path: Path) -> None:
    """Three stacked panels against the sphere count: coverage, protrusion, step rate."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fits = results["fits"]
    fig, (ax1, ax2, ax3) = plt.subplots(3, 1, figsize=(7.0, 9.0), sharex=True)
    for label, style, text in (("min_allowance", "o-", "allowance chosen (<= 4 mm) for 99 % tread coverage"),
                               ("fixed_1mm", "s--", "allowance fixed at 1 mm")):
        n = [r["count"] for r in fits[label]]
        ax1.plot(n, [r["tread_coverage_1mm"] for r in fits[label]], style, label=text)
        ax2.plot(n, [1e3 * r["max_protrusion_m"] for r in fits[label]], style, label=text)
    ax1.axhline(0.99, color="grey", lw=0.8, ls=":")
    ax1.set_ylabel("tread coverage within 1 mm")
    ax1.legend(loc="lower right", fontsize=8)
    ax2.axhline(4.0, color="grey", lw=0.8, ls=":")
    ax2.set_ylabel("max protrusion [mm]")
    rates = results["rates"]
    n = [r["count"] for r in fits["min_allowance"]]
    ax3.plot(n, [rates[f"spheres_{r['budget']}"]["steps_per_s"] for r in fits["min_allowance"]], "o-",
             label="knees as spheres (wheel count on the x axis)")
    for name, ls in (("hulls", "--"), ("mesh", ":")):
        ax3.axhline(rates[name]["steps_per_s"], color="k", ls=ls,
                    label=f"knees as {'exact convex hulls' if name == 'hulls' else 'raw meshes (their hulls)'}")
    ax3.set_ylabel("MuJoCo steps / s (1 thread)")
    ax3.set_xlabel("knee-wheel spheres")
    ax3.set_xscale("log", base=2)
    ax3.set_xticks(list(COUNTS), [str(c) for c in COUNTS])
    ax3.legend(loc="lower left", fontsize=8)
    for ax in (ax1, ax2, ax3):
        ax.grid(alpha=0.3)
    fig.suptitle("Knee-wheel sphere sets: quality and simulation cost (default design)")
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)


if __name__ == "__main__":
    raise SystemExit(main())

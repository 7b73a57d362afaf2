"""The kneedesign side of scripts/check_mjlab_roundtrip.sh (runs in kneedesign's venv).

    python scripts/mjlab_roundtrip_kneedesign.py EXPORT_DIR OUT_DIR [--onnx RUN.onnx]

1. Rebuilds the actor observation of the state mjlab saved (OUT_DIR/obs_state.json) from
   EXPORT_DIR/policy_spec.toml with `kneedesign.export.mjlab.policy_observation` and compares: equal to 1e-5.
2. With --onnx: evaluates the policy in kneedesign's closed-loop engine on one slope case when the engine
   has its policy hook (`kneedesign.sim.policy`); otherwise says so and skips.
Exits 1 if a check fails.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from kneedesign.export.policy_spec import policy_observation, read_policy_spec

OBS_TOL = 1e-5


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("export_dir", type=Path)
    p.add_argument("out_dir", type=Path)
    p.add_argument("--onnx", type=Path)
    p.add_argument("--slope-deg", type=float, default=20.0)
    args = p.parse_args()
    failed = 0

    spec = read_policy_spec(args.export_dir / "policy_spec.toml")
    state = json.loads((args.out_dir / "obs_state.json").read_text())
    ours = policy_observation(spec, state["qpos"], state["qvel"], state["last_action"], state["command"])
    theirs = np.array(state["obs"])
    err = float(np.max(np.abs(ours - theirs))) if ours.shape == theirs.shape else float("inf")
    ok = err <= OBS_TOL
    failed += not ok
    print(f"{'PASS' if ok else 'FAIL'}  observation of the saved state: {len(theirs)} values (mjlab terms "
          f"{state['obs_terms']}), max |kneedesign - mjlab| = {err:.2e} (tolerance {OBS_TOL:g})")
    if not ok and ours.shape == theirs.shape:
        worst = np.argsort(-np.abs(ours - theirs))[:5]
        print("      worst entries (index, kneedesign, mjlab):",
              [(int(i), round(float(ours[i]), 6), round(float(theirs[i]), 6)) for i in worst])

    if args.onnx is not None:
        if importlib.util.find_spec("kneedesign.sim.policy") is None:
            print("SKIP  evaluating the ONNX in kneedesign: this kneedesign has no policy hook "
                  "(kneedesign.sim.policy, the engine issue); run `kneedesign simulate --controller policy "
                  f"--policy {args.onnx} --policy-spec {args.export_dir / 'policy_spec.toml'} --slope "
                  f"{args.slope_deg:g}` once it has")
        else:
            manifest = json.loads((args.export_dir / "export.json").read_text())
            config = args.out_dir / "design.toml"  # the exported design, every parameter
            config.write_text("".join(f"{k} = {json.dumps(v)}\n" for k, v in manifest["params"].items()))
            cmd = [sys.executable, "-m", "kneedesign.cli", "simulate", "--config", str(config),
                   "--controller", "policy", "--policy", str(args.onnx),
                   "--policy-spec", str(args.export_dir / "policy_spec.toml"), "--slope", f"{args.slope_deg:g}",
                   "--command", "0.3,0,0", "--duration", "2", "--json"]
            res = subprocess.run(cmd, capture_output=True, text=True)
            ok = res.returncode == 0
            failed += not ok
            summary = (res.stderr or res.stdout)[-1500:]
            if ok:
                try:
                    m = json.loads(res.stdout)
                    summary = ", ".join(f"{k} {m[k]:.3g}" if isinstance(m[k], float) else f"{k} {m[k]}"
                                        for k in ("status", "giim_mean_deg", "base_contact", "progress_uphill_m",
                                                  "cmd_lin_err_m_s") if k in m)
                except (ValueError, KeyError, TypeError):
                    summary = res.stdout[-1500:]
            print(f"{'PASS' if ok else 'FAIL'}  kneedesign simulate --controller policy on a {args.slope_deg:g} deg "
                  f"slope (exit {res.returncode}): {summary}")
    print(f"{failed} failed" if failed else "all kneedesign checks passed")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

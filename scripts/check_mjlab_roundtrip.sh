#!/usr/bin/env bash
# The training round trip through mjlab (issue "mjlab"): design -> `kneedesign export --target mjlab` ->
# the tasks created on the CPU and checked -> 1 PPO iteration -> ONNX -> back in kneedesign.
#
#   scripts/check_mjlab_roundtrip.sh [OUT_DIR] [design options...]     e.g. scripts/check_mjlab_roundtrip.sh /tmp/rt --tilt 7
#
# Run it from kneedesign's venv (its `python` exports and compares). Environment:
#   MJLAB_VENV       the mjlab venv, made if absent (default ~/.cache/kneedesign/venv-mjlab); pinned to
#                    scripts/mjlab_constraints.txt, the versions that passed (mjlab 1.6.0, mujoco 3.11.0,
#                    mujoco-warp 3.11.0, rsl-rl-lib 5.4.2, torch 2.14.1). A new venv is about 6 GB installed
#                    (torch's CUDA libraries; up to ~3 GB of downloads where no local wheels exist).
#   WARP_CACHE_PATH  Warp's kernel cache (default ~/.cache/kneedesign/warp): the first run compiles MuJoCo
#                    Warp's CPU kernels (~3 min here), later runs load them.
# Steps (each prints PASS / FAIL / SKIP lines; the script exits 1 if any check fails):
#   1. the venv; 2. the export; 3. each task with 4 envs: nu = 12, mass = export.json, one initial state,
#   25 zero-action steps in the crawl: base z within 1 cm of kneedesign's settled height, no base contact,
#   8 ground contacts, GIIM > 0; 4. one PPO iteration on the flat task and its ONNX (input obs [1, 48],
#   output actions [1, 12], run by onnx's reference evaluator); 5. kneedesign rebuilds the observation of
#   one saved state from policy_spec.toml (equal to 1e-5) and evaluates the ONNX on a slope case when its
#   engine has the policy hook (else SKIP).
set -euo pipefail

REPO="$(cd "$(dirname "$0")/.." && pwd)"
OUT="$(mktemp -d)"
if [[ $# -gt 0 && "$1" != -* ]]; then OUT="$1"; shift; fi
VENV="${MJLAB_VENV:-$HOME/.cache/kneedesign/venv-mjlab}"
export WARP_CACHE_PATH="${WARP_CACHE_PATH:-$HOME/.cache/kneedesign/warp}"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
PY="${KNEEDESIGN_PYTHON:-python}"
mkdir -p "$OUT" "$WARP_CACHE_PATH"
T0=$(date +%s)
step() { echo "== [$(( $(date +%s) - T0 )) s] $*"; }
status=0

step "1. mjlab venv $VENV (pins: scripts/mjlab_constraints.txt)"
if [[ ! -x "$VENV/bin/python" ]]; then
  python3.11 -m venv "$VENV"
fi
"$VENV/bin/pip" install -q -c "$REPO/scripts/mjlab_constraints.txt" torch torchvision mjlab onnx
"$VENV/bin/python" -c "import mjlab, mujoco, torch; print('   mjlab', __import__('importlib.metadata').metadata.version('mjlab'), '| mujoco', mujoco.__version__, '| torch', torch.__version__)"

step "2. export: kneedesign export --target mjlab --out $OUT/export $*"
"$PY" -m kneedesign.cli export --target mjlab --out "$OUT/export" --force --quiet "$@"
FLAT="$("$PY" -c "import json,sys; print(json.load(open(sys.argv[1]))['task_ids'][0])" "$OUT/export/export.json")"

step "3. both tasks on the CPU, 4 envs"
"$VENV/bin/python" "$REPO/scripts/mjlab_roundtrip.py" "$OUT/export" "$OUT" --envs 4 --steps 25 \
  > "$OUT/mjlab_checks.log" 2>&1 || status=1
grep -E "^(PASS|FAIL|SKIP|      |all|[0-9]+ failed)" "$OUT/mjlab_checks.log" || { tail -30 "$OUT/mjlab_checks.log"; status=1; }

step "4. one PPO iteration on $FLAT (4 envs) and its ONNX"
rm -rf "$OUT/logs"
if "$VENV/bin/python" "$OUT/export/train.py" "$FLAT" --env.scene.num-envs 4 --agent.max-iterations 1 \
    --agent.logger tensorboard --agent.upload-model False --gpu-ids None --log-root "$OUT/logs" \
    > "$OUT/train.log" 2>&1; then
  grep -E "Iteration time|Mean value loss" "$OUT/train.log" | sed 's/^ */   /' || true
else
  echo "FAIL  train.py (see $OUT/train.log)"; tail -20 "$OUT/train.log"; status=1
fi
ONNX="$(find "$OUT/logs" -name '*.onnx' 2>/dev/null | head -1)"
if [[ -n "$ONNX" ]]; then
  "$VENV/bin/python" - "$ONNX" "$OUT/obs_state.json" <<'EOF' || status=1
import json, sys
import numpy as np, onnx
from onnx.reference import ReferenceEvaluator
model = onnx.load(sys.argv[1])
dims = lambda v: [d.dim_value for d in v.type.tensor_type.shape.dim]
ins, outs = {i.name: dims(i) for i in model.graph.input}, {o.name: dims(o) for o in model.graph.output}
obs = np.array([json.load(open(sys.argv[2]))["obs"]], np.float32)
act = ReferenceEvaluator(model).run(None, {"obs": obs})[0]
ok = ins == {"obs": [1, 48]} and outs == {"actions": [1, 12]} and np.all(np.isfinite(act))
print(f"{'PASS' if ok else 'FAIL'}  ONNX {sys.argv[1].split('/')[-1]}: inputs {ins}, outputs {outs}; actions of the saved "
      f"state {np.round(act[0, :4], 3).tolist()}...")
sys.exit(0 if ok else 1)
EOF
else
  echo "FAIL  no ONNX written under $OUT/logs"; status=1
fi

step "5. back in kneedesign: the observation of the saved state; the ONNX on a slope"
"$PY" "$REPO/scripts/mjlab_roundtrip_kneedesign.py" "$OUT/export" "$OUT" ${ONNX:+--onnx "$ONNX"} || status=1

step "done: $([[ $status == 0 ]] && echo 'all checks passed' || echo 'FAILED') (outputs in $OUT; load: $(cut -d' ' -f1-3 /proc/loadavg))"
exit $status

#!/usr/bin/env bash
# GPU check: on a machine with a GPU, build carp with the wgpu backend, generate data, train IL and
# RL for a few hundred steps through wgpu and print samples/s and the adapter name.
# Usage: scripts/gpu-check.sh [OUT] (default out/gpu-check). Needs a Vulkan/Metal/DX12 driver.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-out/gpu-check}"
STEPS="${CARP_GPU_STEPS:-300}"
command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv || true
command -v vulkaninfo >/dev/null && vulkaninfo --summary 2>/dev/null | grep -E "deviceName|driverName|apiVersion" || true

echo "== build with the wgpu backend (cold build: ~30 min on 2 cores, a few minutes on 16)"
cargo build --release --locked -p carp-tools --features gpu
CARP="${CARGO_TARGET_DIR:-target}/release/carp"

echo "== data"
"$CARP" synth --out "$OUT/synth" --logs 8 --minutes 3 --seed 1
"$CARP" ingest --data "$OUT/synth/data" --maps "$OUT/synth/maps" --out "$OUT/cache"
"$CARP" cache build --index "$OUT/cache/index.arrow" --out "$OUT/cache"

echo "== train IL and RL through wgpu (paper model, batch 64)"
for stage in il rl; do
  sed -e "s/^  stage: .*/  stage: $stage/" -e "s/^  max_steps: .*/  max_steps: $STEPS/" \
    -e "s/^  batch_size: .*/  batch_size: 64/" configs/train/default.yaml > "$OUT/$stage.yaml"
  grep -q "max_steps" "$OUT/$stage.yaml" || sed -i "s/^training:/training:\n  max_steps: $STEPS/" "$OUT/$stage.yaml"
  RUST_LOG=info "$CARP" train --config "$OUT/$stage.yaml" --cache "$OUT/cache" --out "$OUT/run-$stage" \
    --device wgpu --transition-steps 50 --no-resume 2>&1 | tee "$OUT/train-$stage.log"
  python3 - "$OUT/run-$stage/metrics.jsonl" "$stage" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if '"kind":"step"' in l]
rates = [r["samples_per_s"] for r in rows[len(rows)//4:]]
print(f"{sys.argv[2]}: {len(rows)} steps, steady samples/s = {sum(rates)/max(len(rates),1):.1f}")
PY
done

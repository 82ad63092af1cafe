#!/usr/bin/env bash
# wgpu on a software Vulkan adapter (Debian's lavapipe / llvmpipe), no GPU needed: builds carp
# with the `gpu` feature, trains the small model for 2 transition + 3 IL steps and 2 + 2 RL steps
# through wgpu and the same on the flex CPU backend (dropout off, so both draw the same numbers),
# then prints the losses side by side and each step's time. Not part of CI: the cold wgpu build
# takes ~45 min on 2 cores and the first wgpu steps spend minutes in kernel JIT.
# Usage: scripts/wgpu-software-check.sh CACHE [OUT]   (CACHE: any built cache, e.g. out/demo/cache)
set -euo pipefail
cd "$(dirname "$0")/.."
CACHE="${1:?usage: scripts/wgpu-software-check.sh CACHE [OUT]}"
OUT="${2:-out/wgpu-software}"
mkdir -p "$OUT" "${XDG_RUNTIME_DIR:=$OUT/xdg}"
export XDG_RUNTIME_DIR
if ! command -v vulkaninfo >/dev/null; then
  echo "installing Debian's software Vulkan driver (mesa-vulkan-drivers)"
  apt-get install -y mesa-vulkan-drivers libvulkan1 vulkan-tools >/dev/null
fi
vulkaninfo --summary 2>/dev/null | grep -E "deviceName|driverName|apiVersion" || true
cargo build --release --locked -p carp-tools --features gpu
CARP="${CARGO_TARGET_DIR:-target}/release/carp"
for stage in il rl; do
  steps=$([ "$stage" = il ] && echo 3 || echo 2)
  sed -e "s/^  stage: .*/  stage: $stage/" -e "s/^  max_steps: .*/  max_steps: $steps/" \
    -e "s/^  batch_size: .*/  batch_size: 4/" -e "s/^  checkpoint_every: .*/  checkpoint_every: 0/" \
    -e "s/^  dropout: .*/  dropout: 0.0/" configs/train/small.yaml > "$OUT/$stage.yaml"
  for dev in cpu wgpu; do
    "$CARP" train --config "$OUT/$stage.yaml" --cache "$CACHE" --out "$OUT/$stage-$dev" \
      --device "$dev" --transition-steps 2 --no-resume
  done
done
python3 - "$OUT" <<'PY'
import json, sys
out = sys.argv[1]
for stage in ("il", "rl"):
    for part in ("transition/metrics.jsonl", "metrics.jsonl"):
        rows = {d: [json.loads(l) for l in open(f"{out}/{stage}-{d}/{part}")] for d in ("cpu", "wgpu")}
        for c, w in zip(rows["cpu"], rows["wgpu"]):
            rel = abs(c["loss"] - w["loss"]) / max(abs(c["loss"]), 1e-12)
            print(f"{stage:>2} {c['stage']:<10} step {c['step']}: flex {c['loss']:.7g} wgpu {w['loss']:.7g} "
                  f"rel {rel:.1e}  step time flex {c['compute_s']:.2f} s wgpu {w['compute_s']:.2f} s")
PY

#!/usr/bin/env bash
# Reproduces the trainer's open-loop figure on generated data (CPU, small config): IL and RL
# planners trained on 24 x 3 min logs (18 training / 6 validation logs), then `carp eval
# open-loop` on the validation logs, which prints the learned planner's ADE/FDE (the mode
# selector's top mode), the rule-augmented selection, best-of-modes and a constant-velocity
# baseline. About 25 min for IL and 10 min for RL on 2 cores.
# Usage: scripts/il-vs-cv.sh [OUT] (default out/il-vs-cv). Reruns resume.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-out/il-vs-cv}"
EPOCHS="${CARP_IL_EPOCHS:-8}"
RL_STEPS="${CARP_RL_STEPS:-400}"

cargo build --release --locked -p carp-tools
CARP="${CARGO_TARGET_DIR:-target}/release/carp"

"$CARP" synth --out "$OUT/synth" --logs 24 --minutes 3 --seed 7
"$CARP" ingest --data "$OUT/synth/data" --maps "$OUT/synth/maps" --out "$OUT/cache" \
  --config configs/cache/default.yaml
"$CARP" cache build --index "$OUT/cache/index.arrow" --config configs/cache/default.yaml \
  --out "$OUT/cache"

sed -e "s/^  stage: .*/  stage: il/" -e "s/^  epochs: .*/  epochs: $EPOCHS/" -e "s/^  lr: .*/  lr: 1.0e-3/" \
  -e "s/^  max_steps: .*/  max_steps: 0/" -e "s/^  checkpoint_every: .*/  checkpoint_every: 200/" \
  configs/train/small.yaml > "$OUT/il.yaml"
"$CARP" train --config "$OUT/il.yaml" --cache "$OUT/cache" --out "$OUT/run-il" --transition-steps 600

# RL from the same frozen transition model (stage 1 is not repeated).
TM="$OUT/run-il/transition/checkpoints/$(cat "$OUT/run-il/transition/checkpoints/latest")"
# RL at the small config's lr 3e-4 (at 1e-3 PPO's value loss spiked and the rollouts collapsed
# for a hundred steps before recovering, measured on this data); IL above at 1e-3.
sed -e "s/^  stage: .*/  stage: rl/" -e "s/^  max_steps: .*/  max_steps: $RL_STEPS/" \
  -e "s/^  lr: .*/  lr: 3.0e-4/" \
  -e "s/^  checkpoint_every: .*/  checkpoint_every: 200/" configs/train/small.yaml > "$OUT/rl.yaml"
printf '  init_from: %s\n' "$TM" >> "$OUT/rl.yaml"
"$CARP" train --config "$OUT/rl.yaml" --cache "$OUT/cache" --out "$OUT/run-rl"

"$CARP" eval open-loop --run "$OUT/run-il" --cache "$OUT/cache" --max-batches 100
"$CARP" eval open-loop --run "$OUT/run-rl" --cache "$OUT/cache" --max-batches 100

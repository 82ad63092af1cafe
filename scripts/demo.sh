#!/usr/bin/env bash
# The main job end to end on generated nuPlan-format data:
# synth -> ingest -> cache build -> verify -> inspect -> render -> train (IL + RL) -> eval.
# Usage: scripts/demo.sh [OUT]   (default out/demo). Reruns resume / reuse what is there.
# Env: CARP=path/to/carp skips the release build and runs that binary.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-out/demo}"
LOGS="${CARP_DEMO_LOGS:-4}"
MINUTES="${CARP_DEMO_MINUTES:-3}"
STEPS="${CARP_DEMO_STEPS:-150}"

if [ -z "${CARP:-}" ]; then   # CARP=path/to/carp runs an already built binary instead
  echo "== build (release)"
  cargo build --release --locked -p carp-tools
  CARP="${CARGO_TARGET_DIR:-target}/release/carp"
fi

echo "== 1. synth: $LOGS logs x $MINUTES min of nuPlan-format data"
"$CARP" synth --out "$OUT/synth" --logs "$LOGS" --minutes "$MINUTES" --seed 42

echo "== 2. ingest: scenario index + map pack"
"$CARP" ingest --data "$OUT/synth/data" --maps "$OUT/synth/maps" --out "$OUT/cache" \
  --config configs/cache/default.yaml

echo "== 3. cache build"
"$CARP" cache build --index "$OUT/cache/index.arrow" --config configs/cache/default.yaml \
  --out "$OUT/cache"

echo "== 4. verify (with 8 samples recomputed from the logs)"
"$CARP" verify "$OUT/cache" --deep 8

echo "== 5. inspect + render"
"$CARP" inspect "$OUT/cache"
"$CARP" render "$OUT/cache" -o "$OUT/sample.png"

echo "== 6. train: transition model, then IL and RL planners (small config, CPU)"
sed "s/^  max_steps: .*/  max_steps: $STEPS/" configs/train/small.yaml > "$OUT/small.yaml"
sed "s/^  stage: .*/  stage: il/" "$OUT/small.yaml" > "$OUT/small-il.yaml"
"$CARP" train --config "$OUT/small-il.yaml" --cache "$OUT/cache" --out "$OUT/run-il"
"$CARP" train --config "$OUT/small.yaml" --cache "$OUT/cache" --out "$OUT/run-rl" \
  --transition-steps "$STEPS"

echo "== 7. eval: open loop (trained planners) and closed loop (expert, CV, IDM and the RL planner at 1 Hz; CLS-NR, and the devkit OLS on the same scenarios)"
"$CARP" eval open-loop --run "$OUT/run-il" --cache "$OUT/cache"
"$CARP" eval open-loop --run "$OUT/run-rl" --cache "$OUT/cache"
"$CARP" eval closed-loop --index "$OUT/cache/index.arrow" --maps "$OUT/synth/maps" \
  --out "$OUT/eval" --max-scenarios 12 --run "$OUT/run-rl" --one-hz --ols

echo "== done. Picture of a sample: $OUT/sample.png"

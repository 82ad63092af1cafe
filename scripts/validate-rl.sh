#!/usr/bin/env bash
# Choosing the RL stage's settings on a *validation* set, never on the held-out sets: a third synth
# seed (404, other logs on the same map as the training seed 101 and the held-out seeds 202 and
# 303). From a finished recipe run (scripts/reproduce-cpu.sh OUT: its run-il and its RL settings),
# trains PPO variants from the same IL planner (the IL anchor weight `training.rl_il_weight`, and
# optionally cpu-rl-rules.yaml's reward terms), scores IL and each variant closed loop (CLS-NR at
# 1 Hz) on the validation scenarios, and writes VAL/validation.md with each variant's paired
# difference against IL (and the baselines expert, CV, IDM beside them). The held-out sets are not read.
#
# Usage: scripts/validate-rl.sh RECIPE_OUT [VAL]   (default VAL = RECIPE_OUT/validation; reruns resume)
# Env: VAL_LOGS=24 (168 scenarios) WEIGHTS="10 3 1 0.3" RULES=0 (1 adds cpu-rl-rules.yaml at its weight)
#   RL_STEPS=400 SCENARIOS=400 CARP=path/to/carp (default: the dev build, as reproduce-cpu.sh)
# The variant whose weight is cpu-rl.yaml's is RECIPE_OUT/run-rl itself when that run exists (the same
# IL checkpoint and config train the same bytes), so it is not trained again.
set -euo pipefail
cd "$(dirname "$0")/.."
REC="${1:?usage: scripts/validate-rl.sh RECIPE_OUT [VAL]}"
VAL="${2:-$REC/validation}"
VAL_LOGS="${VAL_LOGS:-24}"
WEIGHTS="${WEIGHTS:-10 3 1 0.3}"
RULES="${RULES:-0}"
RL_STEPS="${RL_STEPS:-400}"
SCENARIOS="${SCENARIOS:-400}"
if [ -z "${CARP:-}" ]; then
  cargo build --locked -p carp-tools
  CARP="${CARGO_TARGET_DIR:-target}/debug/carp"
fi
[ -f "$REC/run-il/checkpoints/latest" ] || { echo "validate-rl: $REC/run-il has no checkpoint (run scripts/reproduce-cpu.sh $REC first)" >&2; exit 1; }
IL="$REC/run-il/checkpoints/$(cat "$REC/run-il/checkpoints/latest")"
mkdir -p "$VAL"
D="$VAL/data"
if [ ! -f "$D/cache/manifest.json" ]; then
  echo "== validation data: $VAL_LOGS logs, seed 404"
  "$CARP" synth --out "$D/synth" --logs "$VAL_LOGS" --minutes 3 --seed 404
  "$CARP" ingest --data "$D/synth/data" --maps "$D/synth/maps" --out "$D/cache" --config configs/cache/default.yaml
  "$CARP" cache build --index "$D/cache/index.arrow" --config configs/cache/default.yaml --out "$D/cache"
fi

BASE_W=$(sed -n 's/^  rl_il_weight: *//p' configs/train/cpu-rl.yaml)
RUNS="" # name=run-dir pairs
for w in $WEIGHTS; do
  if awk "BEGIN{exit !($w == $BASE_W)}" && [ -f "$REC/run-rl/checkpoints/latest" ]; then
    RUNS="$RUNS rl-w$w=$REC/run-rl"
    continue
  fi
  sed -e "s/^  max_steps: .*/  max_steps: $RL_STEPS/" -e "s/^  rl_il_weight: .*/  rl_il_weight: $w/" \
    -e "s|^training:|training:\n  init_from: $IL|" configs/train/cpu-rl.yaml > "$VAL/rl-w$w.yaml"
  echo "== train: RL, IL anchor weight $w"
  "$CARP" train --config "$VAL/rl-w$w.yaml" --cache "$REC/train/cache" --out "$VAL/run-rl-w$w"
  RUNS="$RUNS rl-w$w=$VAL/run-rl-w$w"
done
if [ "$RULES" = 1 ]; then
  sed -e "s/^  max_steps: .*/  max_steps: $RL_STEPS/" -e "s|^training:|training:\n  init_from: $IL|" \
    configs/train/cpu-rl-rules.yaml > "$VAL/rl-rules.yaml"
  echo "== train: RL with the rule selector's reward terms"
  "$CARP" train --config "$VAL/rl-rules.yaml" --cache "$REC/train/cache" --out "$VAL/run-rl-rules"
  RUNS="$RUNS rl-rules=$VAL/run-rl-rules"
fi

echo "== closed loop on the validation scenarios (two jobs side by side)"
if [ ! -f "$VAL/cl-base/idm.csv" ]; then # the baselines: under a minute
  "$CARP" eval closed-loop --index "$D/cache/index.arrow" --maps "$D/synth/maps" --out "$VAL/cl-base" \
    --max-scenarios "$SCENARIOS" --planners expert,cv,idm > "$VAL/eval-base.log" 2>&1
fi
jobs_run=0 fail=0
for job in "il=$REC/run-il" $RUNS; do
  name="${job%%=*}" run="${job#*=}"
  [ -f "$VAL/cl-$name/model.csv" ] && continue
  if [ "$jobs_run" -ge 2 ]; then wait -n || fail=1; jobs_run=$((jobs_run - 1)); fi
  "$CARP" eval closed-loop --index "$D/cache/index.arrow" --maps "$D/synth/maps" --out "$VAL/cl-$name" \
    --max-scenarios "$SCENARIOS" --planners "" --run "$run" --cache "$D/cache" --one-hz \
    > "$VAL/eval-$name.log" 2>&1 &
  jobs_run=$((jobs_run + 1))
done
for p in $(jobs -p); do wait "$p" || fail=1; done
if [ "$fail" = 1 ]; then
  tail -n 20 "$VAL"/eval-*.log
  echo "validate-rl: an evaluation job failed (logs: $VAL/eval-*.log)" >&2
  exit 1
fi

{
  echo "# RL settings on the validation set (seed 404, $VAL_LOGS logs)"
  echo
  echo "IL planner: $IL. Closed loop CLS-NR at 1 Hz; each variant paired against IL (bootstrap 95 %)."
  echo
  echo "| planner | CLS-NR |"
  echo "|---|---|"
  sed -n 's/^| \(expert\|cv\|idm\) | [0-9]* | \([0-9.]*\) .*/| \1 | \2 |/p' "$VAL/cl-base/summary.md"
  for name in il $(for j in $RUNS; do echo "${j%%=*}"; done); do
    echo "| $name | $(sed -n 's/^| model | [0-9]* | \([0-9.]*\) .*/\1/p' "$VAL/cl-$name/summary.md") |"
  done
  echo
  for j in $RUNS; do
    name="${j%%=*}"
    echo "    $name - IL:"
    python3 scripts/paired-cls.py "$VAL/cl-il/model.csv" "$VAL/cl-$name/model.csv" | sed 's/^/      /'
  done
} > "$VAL/validation.md"
cat "$VAL/validation.md"

#!/usr/bin/env bash
# The main job end to end on generated nuPlan-format data:
# synth -> ingest -> cache build -> verify -> inspect -> render -> train (IL + RL) -> eval.
# Usage: scripts/demo.sh [OUT]   (default out/demo). Reruns resume / reuse what is there.
# Env: CARP=path/to/carp skips the build and runs that binary. The build is cargo's dev profile:
# Cargo.toml builds every dependency and the hot crates (sim, train, synth) at opt-level 3 there,
# and it is the build scripts/test.sh makes, so a fresh machine compiles burn + arrow once.
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-out/demo}"
LOGS="${CARP_DEMO_LOGS:-4}"
MINUTES="${CARP_DEMO_MINUTES:-3}"
STEPS="${CARP_DEMO_STEPS:-150}"
# Open loop rolls out all 60 modes of every sample (~1 s per sample on 2 cores): 4 batches of 32
# samples of the validation log keep it to ~2 min per planner.
OL_BATCHES="${CARP_DEMO_OL_BATCHES:-4}"

if [ -z "${CARP:-}" ]; then   # CARP=path/to/carp runs an already built binary instead
  echo "== build (dev profile, dependencies optimised)"
  cargo build --locked -p carp-tools
  CARP="${CARGO_TARGET_DIR:-target}/debug/carp"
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

echo "== 6. train: transition model + IL planner, then the RL planner (PPO from the IL planner; small config, CPU)"
sed "s/^  max_steps: .*/  max_steps: $STEPS/" configs/train/small.yaml > "$OUT/small.yaml"
sed "s/^  stage: .*/  stage: il/" "$OUT/small.yaml" > "$OUT/small-il.yaml"
"$CARP" train --config "$OUT/small-il.yaml" --cache "$OUT/cache" --out "$OUT/run-il" \
  --transition-steps "$STEPS"
IL="$OUT/run-il/checkpoints/$(cat "$OUT/run-il/checkpoints/latest")"
# The CPU recipe's RL settings (configs/train/cpu-rl.yaml), started from the IL planner (whose
# transition model has small.yaml's one layer, not the recipe's two, and whose model section has
# none of the recipe's post-processes of the predictions: the demo keeps small.yaml's model).
sed -e "s/^  max_steps: .*/  max_steps: $STEPS/" -e "s|^training:|training:\n  init_from: $IL|" \
  -e "/^  transition_layers:/d" -e "/^  leader_clamp:/d" -e "/^  lane_snap:/d" \
  configs/train/cpu-rl.yaml > "$OUT/rl.yaml"
"$CARP" train --config "$OUT/rl.yaml" --cache "$OUT/cache" --out "$OUT/run-rl"

echo "== 7. eval: open loop (trained planners, validation log) and closed loop (expert, CV, IDM, IL and RL; learned planners at 1 Hz; CLS-NR, and the devkit OLS on the same scenarios)"
# The IL and RL evaluations run side by side (each keeps about one core busy), each into its
# own log, printed when both are done.
evaluate() { # $1 = il | rl
  local r="$1" eval_dir planners
  "$CARP" eval open-loop --run "$OUT/run-$r" --cache "$OUT/cache" --max-batches "$OL_BATCHES" \
    --json-out "$OUT/open-loop-$r.json"
  if [ "$r" = rl ]; then eval_dir="$OUT/eval" planners="expert,cv,idm"; else eval_dir="$OUT/eval-il" planners=""; fi
  "$CARP" eval closed-loop --index "$OUT/cache/index.arrow" --maps "$OUT/synth/maps" \
    --out "$eval_dir" --max-scenarios 12 --planners "$planners" --run "$OUT/run-$r" --one-hz --ols
}
evaluate rl > "$OUT/eval-rl.log" 2>&1 &
RL_PID=$!
evaluate il > "$OUT/eval-il.log" 2>&1 &
IL_PID=$!
STATUS=0
wait "$RL_PID" || STATUS=$?
wait "$IL_PID" || STATUS=$?
cat "$OUT/eval-il.log" "$OUT/eval-rl.log"
if [ "$STATUS" != 0 ]; then
  echo "demo: an evaluation failed (exit $STATUS); its log is above" >&2
  exit "$STATUS"
fi

echo "== results (closed loop and OLS: 12 scenarios of the demo's logs; ADE: $((OL_BATCHES * 32)) samples of the validation log)"
python3 - "$OUT" <<'PY' | tee "$OUT/results.md"
import json, sys
out = sys.argv[1]
def rows(path):
    r = {}
    for line in open(path).read().splitlines()[2:]:
        c = [x.strip() for x in line.strip("|").split("|")]
        r[c[0]] = c[2]
    return r
cls, ols = rows(f"{out}/eval/summary.md"), rows(f"{out}/eval/ols.md")
cls["il"] = rows(f"{out}/eval-il/summary.md")["model"]
ols["il"] = rows(f"{out}/eval-il/ols.md")["model"]
cls["rl"], ols["rl"] = cls.pop("model"), ols.pop("model")
ol = {r: json.load(open(f"{out}/open-loop-{r}.json")) for r in ("il", "rl")}
ade = {"cv": ol["il"]["cv_ade"], "il": ol["il"]["ade"], "rl": ol["rl"]["ade"]}
print("| planner | CLS-NR | OLS | open-loop ADE [m] |")
print("|---|---|---|---|")
for p in ("expert", "cv", "idm", "il", "rl"):
    a = f"{ade[p]:.2f}" if p in ade else "-"
    print(f"| {p} | {cls[p]} | {ols[p]} | {a} |")
PY
echo "== done. Picture of a sample: $OUT/sample.png"

#!/usr/bin/env bash
# The CPU recipe of issue 11: on generated nuPlan-format data, train the transition model, an IL
# planner and an RL planner (PPO fine-tuning of the IL planner; plus the vanilla-autoregression RL
# ablation from the same IL planner) on training logs, then
# evaluate expert, constant velocity, IDM, IL and RL on scenarios of *held-out* logs (another
# synth seed: other logs on the same map): closed loop (CLS-NR, devkit-exact metrics), open loop
# (devkit OLS) and carp's open-loop ADE on the held-out cache, and the transition model alone on every
# held-out sample (its expert-overlap rate against floors built from the log). Writes OUT/results.md.
#
# Usage: scripts/reproduce-cpu.sh [OUT]   (default out/reproduce-cpu; reruns resume)
# Env (defaults = the recipe): TRAIN_LOGS=24 EVAL_LOGS=12 MINUTES=3 TM_STEPS=6400 RL_STEPS=400
#   TM_RESTART=0 (N > 0: a warm restart of stage 1, N more transition steps from its last checkpoint
#   with a fresh optimiser and learning-rate schedule, run-tm-restart; the planners then train on it)
#   IL_EPOCHS=6 SCENARIOS=96 (12 held-out logs give 84) OL_BATCHES=10 ABLATION=1 (0 skips the vanilla-RL run)
#   EVAL2_LOGS=24 (a second held-out set, seed 303, 168 scenarios, closed loop CLS-NR only; 0 skips it)
#   RL_EXTEND=0 (N > RL_STEPS: also resume a copy of the RL run to N PPO steps, run-rl-ext, evaluated
#   beside it; its first RL_STEPS steps are run-rl's; the resumed part matches one long run when
#   RL_STEPS is a multiple of ppo.update_interval, 8, where the PPO old policy is re-taken anyway)
#   SCENARIOS2=400: the paired RL - IL figure needs both sets (84 scenarios alone gave intervals of
#   +-0.07, wider than the gaps between the learned planners)
#   RULES=0 (1 adds the RL run with the rule selector's reward terms, configs/train/cpu-rl-rules.yaml)
# Learned planners are scored CLS-NR + OLS; CLS-R (reactive agents) for the baselines only. 24
# held-out scenarios could not rank planners closer than ~0.1 (single scenarios flip between 0 and 1),
# hence 84; each learned planner then takes ~10 min of closed loop on 2 quiet cores, plus its OLS.
#   CARP=path/to/carp (default: the dev-profile build `cargo build` makes, which optimises the
#   dependencies and the hot crates (sim, train, synth) at opt-level 3 and shares its target folder
#   with scripts/test.sh, so a fresh machine builds once)
set -euo pipefail
cd "$(dirname "$0")/.."
OUT="${1:-out/reproduce-cpu}"
TRAIN_LOGS="${TRAIN_LOGS:-24}"
EVAL_LOGS="${EVAL_LOGS:-12}"
MINUTES="${MINUTES:-3}"
TM_STEPS="${TM_STEPS:-6400}"
TM_RESTART="${TM_RESTART:-0}"
RL_STEPS="${RL_STEPS:-400}"
IL_EPOCHS="${IL_EPOCHS:-6}"
SCENARIOS="${SCENARIOS:-96}"
OL_BATCHES="${OL_BATCHES:-10}"
ABLATION="${ABLATION:-1}"
RULES="${RULES:-0}"
EVAL2_LOGS="${EVAL2_LOGS:-24}"
SCENARIOS2="${SCENARIOS2:-400}"
RL_EXTEND="${RL_EXTEND:-0}"
if [ -z "${CARP:-}" ]; then
  cargo build --locked -p carp-tools
  CARP="${CARGO_TARGET_DIR:-target}/debug/carp"
fi
mkdir -p "$OUT"
T0=$(date +%s)
stamp() { echo "$(( $(date +%s) - T0 )) s  $*" | tee -a "$OUT/times.txt"; }
: > "$OUT/times.txt"

echo "== data: $TRAIN_LOGS training logs (seed 101), $EVAL_LOGS + $EVAL2_LOGS held-out logs (seeds 202, 303), $MINUTES min each"
SETS="train eval"
[ "$EVAL2_LOGS" -gt 0 ] && SETS="train eval eval2"
for set in $SETS; do
  case "$set" in
    train) n=$TRAIN_LOGS; seed=101 ;;
    eval) n=$EVAL_LOGS; seed=202 ;;
    *) n=$EVAL2_LOGS; seed=303 ;;
  esac
  [ -f "$OUT/$set/cache/manifest.json" ] && continue
  "$CARP" synth --out "$OUT/$set/synth" --logs "$n" --minutes "$MINUTES" --seed "$seed"
  "$CARP" ingest --data "$OUT/$set/synth/data" --maps "$OUT/$set/synth/maps" --out "$OUT/$set/cache" \
    --config configs/cache/default.yaml
  "$CARP" cache build --index "$OUT/$set/cache/index.arrow" --config configs/cache/default.yaml \
    --out "$OUT/$set/cache"
done
"$CARP" inspect "$OUT/train/cache" | tee "$OUT/train-mix.txt"
stamp "data"

echo "== train: transition model ($TM_STEPS steps, configs/train/cpu-transition.yaml)"
sed "s/^  max_steps: .*/  max_steps: $TM_STEPS/" configs/train/cpu-transition.yaml > "$OUT/transition.yaml"
"$CARP" train --config "$OUT/transition.yaml" --cache "$OUT/train/cache" --out "$OUT/run-tm"
stamp "transition"
TM="$OUT/run-tm/checkpoints/$(cat "$OUT/run-tm/checkpoints/latest")"
TM_RUN="$OUT/run-tm"
if [ "$TM_RESTART" -gt 0 ]; then
  echo "== train: transition model, warm restart ($TM_RESTART steps from $TM, fresh optimiser and schedule)"
  sed -e "s/^  max_steps: .*/  max_steps: $TM_RESTART/" -e "s|^training:|training:\n  init_from: $TM|" \
    "$OUT/transition.yaml" > "$OUT/transition-restart.yaml"
  "$CARP" train --config "$OUT/transition-restart.yaml" --cache "$OUT/train/cache" --out "$OUT/run-tm-restart"
  stamp "transition restart"
  TM="$OUT/run-tm-restart/checkpoints/$(cat "$OUT/run-tm-restart/checkpoints/latest")"
  TM_RUN="$OUT/run-tm-restart"
fi
echo "== train: IL planner ($IL_EPOCHS epochs) on the frozen transition model"
sed -e "s/^  epochs: .*/  epochs: $IL_EPOCHS/" -e "s|^training:|training:\n  init_from: $TM|" \
  configs/train/cpu-il.yaml > "$OUT/il.yaml"
"$CARP" train --config "$OUT/il.yaml" --cache "$OUT/train/cache" --out "$OUT/run-il"
stamp "IL"
IL="$OUT/run-il/checkpoints/$(cat "$OUT/run-il/checkpoints/latest")"
rl_config() { # $1 source config, $2 output
  sed -e "s/^  max_steps: .*/  max_steps: $RL_STEPS/" -e "s|^training:|training:\n  init_from: $IL|" "$1" > "$2"
}
echo "== train: RL planner ($RL_STEPS PPO steps) from the IL planner (its transition model frozen)"
rl_config configs/train/cpu-rl.yaml "$OUT/rl.yaml"
"$CARP" train --config "$OUT/rl.yaml" --cache "$OUT/train/cache" --out "$OUT/run-rl"
stamp "RL"
RUNS="il rl"
if [ "$RL_EXTEND" -gt "$RL_STEPS" ]; then
  echo "== train: RL extended to $RL_EXTEND PPO steps (resumes a copy of run-rl)"
  # The config hash ignores max_steps, so the copy resumes from run-rl's last checkpoint.
  [ -d "$OUT/run-rl-ext" ] || cp -r "$OUT/run-rl" "$OUT/run-rl-ext"
  sed "s/^  max_steps: .*/  max_steps: $RL_EXTEND/" "$OUT/rl.yaml" > "$OUT/rl-ext.yaml"
  "$CARP" train --config "$OUT/rl-ext.yaml" --cache "$OUT/train/cache" --out "$OUT/run-rl-ext"
  stamp "RL extended"
  RUNS="$RUNS rl-ext"
fi
if [ "$ABLATION" = 1 ]; then
  echo "== train: ablation, RL with vanilla autoregression"
  rl_config configs/train/cpu-rl-vanilla.yaml "$OUT/rl-vanilla.yaml"
  "$CARP" train --config "$OUT/rl-vanilla.yaml" --cache "$OUT/train/cache" --out "$OUT/run-rl-vanilla"
  stamp "RL vanilla"
  RUNS="il rl rl-vanilla"
fi
if [ "$RULES" = 1 ]; then
  echo "== train: RL with the rule selector's reward terms (at-fault collisions, red lights)"
  rl_config configs/train/cpu-rl-rules.yaml "$OUT/rl-rules.yaml"
  "$CARP" train --config "$OUT/rl-rules.yaml" --cache "$OUT/train/cache" --out "$OUT/run-rl-rules"
  stamp "RL rules"
  RUNS="$RUNS rl-rules"
fi
TRAIN_S=$(( $(date +%s) - T0 ))

echo "== eval on the held-out logs (two jobs side by side: each keeps about one core busy)"
EV="$OUT/train/../eval"
eval_run() { # $1 = a run name of RUNS: open loop, then closed loop (CLS-NR + OLS) at 1 Hz
  "$CARP" eval open-loop --run "$OUT/run-$1" --cache "$EV/cache" --val-every 1 --max-batches "$OL_BATCHES" --json \
    > "$OUT/open-loop-$1.json"
  "$CARP" eval closed-loop --index "$EV/cache/index.arrow" --maps "$EV/synth/maps" --out "$OUT/cl-$1" \
    --max-scenarios "$SCENARIOS" --planners "" --run "$OUT/run-$1" --cache "$EV/cache" --one-hz --ols
}
eval_base() {
  "$CARP" eval closed-loop --index "$EV/cache/index.arrow" --maps "$EV/synth/maps" --out "$OUT/cl-base" \
    --max-scenarios "$SCENARIOS" --planners expert,cv,idm --ols --reactive
}
EV2="$OUT/eval2"
eval2() { # $1 = base or a run name: closed loop (CLS-NR) on the second held-out set
  if [ "$1" = base ]; then set -- base --planners expert,cv,idm
  else set -- "$1" --planners "" --run "$OUT/run-$1" --cache "$EV2/cache" --one-hz; fi
  "$CARP" eval closed-loop --index "$EV2/cache/index.arrow" --maps "$EV2/synth/maps" --out "$OUT/cl2-$1" \
    --max-scenarios "$SCENARIOS2" "${@:2}"
}
JOBS="base $RUNS"
[ "$EVAL2_LOGS" -gt 0 ] && for r in base $RUNS; do JOBS="$JOBS 2:$r"; done
jobs_run=0 fail=0
for job in $JOBS; do
  if [ "$jobs_run" -ge 2 ]; then wait -n || fail=1; jobs_run=$((jobs_run - 1)); fi
  case "$job" in
    base) eval_base > "$OUT/eval-base.log" 2>&1 & ;;
    2:*) eval2 "${job#2:}" > "$OUT/eval2-${job#2:}.log" 2>&1 & ;;
    *) eval_run "$job" > "$OUT/eval-$job.log" 2>&1 & ;;
  esac
  jobs_run=$((jobs_run + 1))
done
# `wait` alone would hide a failed job: collect each status.
for p in $(jobs -p); do wait "$p" || fail=1; done
if [ "$fail" = 1 ]; then
  tail -n 20 "$OUT"/eval*-*.log
  echo "an evaluation job failed (logs: $OUT/eval*-*.log)" >&2
  exit 1
fi
stamp "eval"
echo "== the transition model alone on every held-out sample (seconds)"
"$CARP" eval open-loop --run "$TM_RUN" --cache "$EV/cache" --val-every 1 --max-batches 1000000 \
  --transition-only --json-out "$OUT/transition-all.json" > "$OUT/transition-all.txt"

echo "== results"
{
  echo "# CPU recipe results"
  echo
  echo "Machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs); load at the end $(cut -d' ' -f1-3 /proc/loadavg)."
  echo "Data: $TRAIN_LOGS training logs, $EVAL_LOGS + $EVAL2_LOGS held-out logs (two sets) x $MINUTES min. Training wall time: $TRAIN_S s."
  echo "Command: scripts/reproduce-cpu.sh $OUT (TRAIN_LOGS=$TRAIN_LOGS EVAL_LOGS=$EVAL_LOGS EVAL2_LOGS=$EVAL2_LOGS MINUTES=$MINUTES TM_STEPS=$TM_STEPS TM_RESTART=$TM_RESTART IL_EPOCHS=$IL_EPOCHS RL_STEPS=$RL_STEPS SCENARIOS=$SCENARIOS)"
  echo
  echo "Closed loop (CLS-NR, held-out scenarios; learned planners queried at 1 Hz):"
  echo
  head -2 "$OUT/cl-base/summary.md"
  tail -n +3 "$OUT/cl-base/summary.md"
  for r in $RUNS; do tail -n +3 "$OUT/cl-$r/summary.md" | sed "s/^| model |/| $r |/"; done
  echo
  if [ "$EVAL2_LOGS" -gt 0 ]; then
    echo "Closed loop (CLS-NR) on the second held-out set ($EVAL2_LOGS logs, seed 303):"
    echo
    head -2 "$OUT/cl2-base/summary.md"
    tail -n +3 "$OUT/cl2-base/summary.md"
    for r in $RUNS; do tail -n +3 "$OUT/cl2-$r/summary.md" | sed "s/^| model |/| $r |/"; done
    echo
  fi
  echo "Closed loop with reactive agents (CLS-R, the devkit's IDM agents, same scenarios; baselines only):"
  echo
  head -2 "$OUT/cl-base/summary_reactive.md"
  tail -n +3 "$OUT/cl-base/summary_reactive.md"
  echo
  echo "Open loop (devkit OLS metric set, same scenarios):"
  echo
  head -2 "$OUT/cl-base/ols.md"
  tail -n +3 "$OUT/cl-base/ols.md"
  for r in $RUNS; do tail -n +3 "$OUT/cl-$r/ols.md" | sed "s/^| model |/| $r |/"; done
  echo
  echo "carp open-loop on the held-out cache (ADE/FDE over 8 s at 1 s steps, m):"
  echo
  echo "| planner | samples | top-mode ADE | selected ADE | CV ADE | selector top-1 (majority) | transition agent ADE (CV agents) | expert overlaps predicted (at fault) |"
  echo "|---|---|---|---|---|---|---|---|"
  for r in $RUNS; do
    python3 - "$OUT/open-loop-$r.json" "$r" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
def f(x):
    return "n/a" if x is None else f"{x:.3f}"
print(
    f"| {sys.argv[2]} | {d['samples']} | {f(d['top_ade'])} | {f(d['ade'])} | {f(d['cv_ade'])} | "
    f"{f(d['selector_accuracy'])} ({f(d['selector_majority_baseline'])}) | "
    f"{f(d['transition_agents'][0])} ({f(d['cv_agents'][0])}) | "
    f"{f(d['expert_collision_predicted'])} ({f(d['expert_collision_predicted_at_fault'])}) |"
)
PY
  done
  echo
  echo "The transition model ($(basename "$TM_RUN")) alone on all held-out samples: how often the logged expert's"
  echo "future overlaps predicted agents, against predictions made from the log (docs/planner-diagnostics.md,"
  echo "\"floors built from the log\"; 'standing held' never foresees a standing car's start):"
  echo
  python3 - "$OUT/transition-all.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
b = d["expert_overlap_baselines"]
pct = lambda v: f"{100 * v[0]:.1f} % ({100 * v[1]:.1f} %)"
print(f"| predictor ({d['samples']} samples) | expert overlaps (at fault) | agent ADE / FDE m |")
print("|---|---|---|")
print(f"| transition model | {pct([d['expert_collision_predicted'], d['expert_collision_predicted_at_fault']])} | "
      f"{d['transition_agents'][0]:.3f} / {d['transition_agents'][1]:.3f} |")
print(f"| constant-velocity agents | {pct(b['constant_velocity'])} | {d['cv_agents'][0]:.3f} / {d['cv_agents'][1]:.3f} |")
print(f"| log, standing agents held | {pct(b['standing_held'])} | |")
print(f"| log, held only without a light cue ({100 * b['light_cue']:.1f} % cued) | {pct(b['standing_held_uncued'])} | |")
PY
  echo
  echo "Paired CLS-NR differences over the same scenarios (bootstrap 95 % interval; 0 inside = not significant):"
  echo
  both() { # a closed-loop CSV of set 1, and of set 2 beside it when that set was run
    if [ "$EVAL2_LOGS" -gt 0 ]; then echo "$OUT/$1,$OUT/${1/#cl-/cl2-}"; else echo "$OUT/$1"; fi
  }
  PAIRS=("cl-il/model.csv cl-rl/model.csv RL-IL" "cl-base/idm.csv cl-rl/model.csv RL-IDM"
    "cl-base/cv.csv cl-il/model.csv IL-CV")
  if [ "$RL_EXTEND" -gt "$RL_STEPS" ]; then
    PAIRS+=("cl-il/model.csv cl-rl-ext/model.csv RL($RL_EXTEND)-IL" "cl-rl/model.csv cl-rl-ext/model.csv RL($RL_EXTEND)-RL($RL_STEPS)")
  fi
  for pair in "${PAIRS[@]}"; do
    set -- $pair
    if [ "$EVAL2_LOGS" -gt 0 ]; then echo "    $3, both held-out sets:"; else echo "    $3:"; fi
    python3 scripts/paired-cls.py "$(both "$1")" "$(both "$2")" | sed 's/^/      /'
  done
  echo
  echo "Stage times (s since start):"
  echo
  sed 's/^/    /' "$OUT/times.txt"
} > "$OUT/results.md"
cat "$OUT/results.md"

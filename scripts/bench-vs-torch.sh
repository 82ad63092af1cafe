#!/usr/bin/env bash
# carp's train benchmark (`carp bench --what train`: paper-size model, D = 256, batch 64, flex CPU)
# and the PyTorch reference of the same model (bench/torch_reference.py) back to back with the same
# thread count; prints samples/s of each, the ratio carp / torch, parameter counts and peak RSS.
#
# Usage: scripts/bench-vs-torch.sh            (THREADS=2 by default)
#        SMALL=1 scripts/bench-vs-torch.sh    (configs/train/small.yaml: D = 64, 1 layer, 4 heads)
# Env:   CARP=path/to/carp (default: $CARGO_TARGET_DIR/debug/carp, built with
#        `cargo build --workspace --bins` if missing: deps and carp-train are optimised in dev
#        builds, see Cargo.toml; a `-p carp-tools` build would unify burn's features differently
#        and rebuild it)
#        TORCH_PYTHON=python with torch (default: $HOME/.cache/carp/torch-venv/bin/python, else python3)
#        THREADS=2  STEPS=3 (timed steps per stage after one warm-up, as carp's bench)
#        OUT=out/bench-vs-torch
# torch is a benchmark-only dependency: `python3 -m venv ~/.cache/carp/torch-venv &&
# ~/.cache/carp/torch-venv/bin/pip install torch`.
set -euo pipefail
cd "$(dirname "$0")/.."
THREADS="${THREADS:-2}"
STEPS="${STEPS:-3}"
OUT="${OUT:-out/bench-vs-torch}"
CARP="${CARP:-${CARGO_TARGET_DIR:-target}/debug/carp}"
SMALL="${SMALL:-0}"
if [ "$SMALL" = 1 ]; then
  export CARP_BENCH_TRAIN_CONFIG=configs/train/small.yaml
  TORCH_MODEL=(--d-model 64 --layers 1 --heads 4)
else
  TORCH_MODEL=()
fi
if [ -z "${TORCH_PYTHON:-}" ]; then
  if [ -x "$HOME/.cache/carp/torch-venv/bin/python" ]; then
    TORCH_PYTHON="$HOME/.cache/carp/torch-venv/bin/python"
  else
    TORCH_PYTHON=python3
  fi
fi
"$TORCH_PYTHON" -c "import torch" 2>/dev/null || {
  echo "bench-vs-torch: $TORCH_PYTHON has no torch (pip install torch into a venv; see the header)" >&2
  exit 2
}
if [ ! -x "$CARP" ]; then
  echo "== building carp (dev profile, optimised deps + carp-train)"
  cargo build --locked --workspace --bins
fi
mkdir -p "$OUT/empty"
export RAYON_NUM_THREADS="$THREADS" OMP_NUM_THREADS="$THREADS" MKL_NUM_THREADS="$THREADS"
export CARP_BENCH_TRAIN_STEPS="$STEPS"
echo "== machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), load $(cut -d' ' -f1-3 /proc/loadavg)"
NICE="${NICE:-10}"
: > "$OUT/carp.jsonl"
for stage in il rl; do
  # One process per stage, so each peak RSS is the stage's own.
  echo "== carp bench --what train, $stage ($THREADS threads, nice $NICE, load $(cut -d' ' -f1-3 /proc/loadavg))"
  CARP_BENCH_TRAIN_STAGE=$stage /usr/bin/time -f "%M %e %U %S" -o "$OUT/carp-$stage.time" \
    nice -n "$NICE" "$CARP" bench --what train --out "$OUT/empty" --json | tee -a "$OUT/carp.jsonl"
done
echo "== torch reference ($THREADS threads, nice $NICE, load $(cut -d' ' -f1-3 /proc/loadavg))"
/usr/bin/time -f "%M %e %U %S" -o "$OUT/torch.time" nice -n "$NICE" "$TORCH_PYTHON" -W ignore bench/torch_reference.py \
  --threads "$THREADS" --steps "$STEPS" "${TORCH_MODEL[@]}" --json 2> >(grep -v -i numpy >&2) | tee "$OUT/torch.json"
python3 - "$OUT" <<'PY'
import json, sys
out = sys.argv[1]
carp = {}
for line in open(f"{out}/carp.jsonl"):
    line = line.strip()
    if line.startswith("{"):
        r = json.loads(line)
        carp[r["metric"]] = r["value"]
def pick(prefix):
    return next((v for k, v in carp.items() if k.startswith(prefix)), float("nan"))
torch = json.loads(open(f"{out}/torch.json").read().strip().splitlines()[-1])
# /usr/bin/time: peak RSS (KiB), wall, user and system seconds (its last line).
runs = [open(f"{out}/carp-{s}.time").read().split()[-4:] for s in ("il", "rl")]
crss = max(int(r[0]) for r in runs)
cwall = sum(float(r[1]) for r in runs)
ccpu = sum(float(r[2]) + float(r[3]) for r in runs)
trss, twall, tuser, tsys = open(f"{out}/torch.time").read().split()[-4:]
tcpu = float(tuser) + float(tsys)
il, rl = pick("train IL (samples"), pick("train RL (samples")
il_rss, rl_rss = (int(r[0]) / 2**20 for r in runs)
params = pick("train parameters")
print()
print(f"{'':24}{'carp (burn flex)':>18}{'torch':>12}{'carp/torch':>12}")
print(f"{'IL samples/s':24}{il:18.2f}{torch['il_samples_per_s']:12.2f}{il / torch['il_samples_per_s']:12.2f}")
print(f"{'RL samples/s':24}{rl:18.2f}{torch['rl_samples_per_s']:12.2f}{rl / torch['rl_samples_per_s']:12.2f}")
print(f"{'peak RSS (GiB)':24}{int(crss) / 2**20:18.2f}{int(trss) / 2**20:12.2f}{int(crss) / int(trss):12.2f}")
print(f"{'carp peak RSS IL / RL':24}{f'{il_rss:.2f} / {rl_rss:.2f}':>18}")
print(f"{'parameters':24}{params:18,.0f}{torch['params_total']:12,}")
print(f"{'wall (s)':24}{float(cwall):18.1f}{float(twall):12.1f}")
# Cores kept busy on average over the whole process (start-up and warm-up included).
print(f"{'cores busy (cpu / wall)':24}{ccpu / cwall:18.2f}{tcpu / float(twall):12.2f}")
PY

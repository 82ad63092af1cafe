#!/usr/bin/env bash
# carp's train benchmark (`carp bench --what train`: paper-size model, D = 256, batch 64, flex CPU)
# and the PyTorch reference of the same model (bench/torch_reference.py) back to back with the same
# thread count; prints samples/s of each, the ratio carp / torch, parameter counts and peak RSS.
#
# Usage: scripts/bench-vs-torch.sh            (THREADS=2 by default)
# Env:   CARP=path/to/release/carp (default: $CARGO_TARGET_DIR/release/carp, built if missing)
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
CARP="${CARP:-${CARGO_TARGET_DIR:-target}/release/carp}"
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
  echo "== building carp (release)"
  cargo build --release --locked -p carp-tools
fi
mkdir -p "$OUT/empty"
export RAYON_NUM_THREADS="$THREADS" OMP_NUM_THREADS="$THREADS" MKL_NUM_THREADS="$THREADS"
export CARP_BENCH_TRAIN_STEPS="$STEPS"
echo "== machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), load $(cut -d' ' -f1-3 /proc/loadavg)"
echo "== carp bench --what train ($THREADS threads)"
/usr/bin/time -f "%M %e" -o "$OUT/carp.time" "$CARP" bench --what train --out "$OUT/empty" --json \
  | tee "$OUT/carp.jsonl"
echo "== torch reference ($THREADS threads)"
/usr/bin/time -f "%M %e" -o "$OUT/torch.time" "$TORCH_PYTHON" -W ignore bench/torch_reference.py \
  --threads "$THREADS" --steps "$STEPS" --json 2> >(grep -v -i numpy >&2) | tee "$OUT/torch.json"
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
crss, cwall = open(f"{out}/carp.time").read().split()[-2:]
trss, twall = open(f"{out}/torch.time").read().split()[-2:]
il, rl = pick("train IL"), pick("train RL")
params = pick("train parameters")
print()
print(f"{'':24}{'carp (burn flex)':>18}{'torch':>12}{'carp/torch':>12}")
print(f"{'IL samples/s':24}{il:18.2f}{torch['il_samples_per_s']:12.2f}{il / torch['il_samples_per_s']:12.2f}")
print(f"{'RL samples/s':24}{rl:18.2f}{torch['rl_samples_per_s']:12.2f}{rl / torch['rl_samples_per_s']:12.2f}")
print(f"{'peak RSS (GiB)':24}{int(crss) / 2**20:18.2f}{int(trss) / 2**20:12.2f}{int(crss) / int(trss):12.2f}")
print(f"{'parameters':24}{params:18,.0f}{torch['params_total']:12,}")
print(f"{'wall (s)':24}{float(cwall):18.1f}{float(twall):12.1f}")
PY

#!/usr/bin/env bash
# One-shot backend check of the trainer: device / adapter name, the losses of the first 3 steps
# of each stage (model dropout off) against flex within 1e-3 relative, IL and RL samples/s at
# several batch sizes, and peak memory (host RSS; GPU memory from nvidia-smi when present).
#
#   scripts/gpu-check.sh --device cpu    CI path: tiny generated cache, small model
#                                        (configs/train/small.yaml), batches 4 and 8; well
#                                        under a minute once carp is built. On the CPU the
#                                        loss check compares flex with flex (trivially equal):
#                                        it exercises the script path.
#   scripts/gpu-check.sh --device wgpu   GPU machine: paper model (configs/train/default.yaml),
#                                        batches 64 / 256 / 1024, one process per batch size so
#                                        an out-of-memory at 1024 still leaves the others.
#
# Options / env:
#   --out DIR          work folder (default out/gpu-check-<device>)
#   --batches LIST     override the batch sizes (comma-separated)
#   --config FILE      override the training config
#   CARP=path          carp binary to use. GPU machine: a `--features gpu` release build made
#                      on the CPU box and carried over (no build there; see docs/gpu-check.md).
#                      Default: $CARGO_TARGET_DIR/{release,debug}/carp, built (debug, CPU
#                      features) when missing.
#   GPU_CHECK_STEPS    timed steps per stage and batch size (default 1 on cpu, 3 on wgpu)
set -euo pipefail
cd "$(dirname "$0")/.."
DEVICE=cpu
OUT=""
BATCHES=""
CONFIG=""
while [ $# -gt 0 ]; do
  case "$1" in
    --device) DEVICE="$2"; shift 2 ;;
    --out) OUT="$2"; shift 2 ;;
    --batches) BATCHES="$2"; shift 2 ;;
    --config) CONFIG="$2"; shift 2 ;;
    -h|--help) sed -n 2,26p "$0"; exit 0 ;;
    *) echo "gpu-check: unknown argument $1" >&2; exit 2 ;;
  esac
done
OUT="${OUT:-out/gpu-check-$DEVICE}"
T="${CARGO_TARGET_DIR:-target}"
if [ -z "${CARP:-}" ]; then
  if [ -x "$T/release/carp" ] && [ "$DEVICE" != cpu ]; then
    CARP="$T/release/carp"
  else
    cargo build --locked -p carp-tools
    CARP="$T/debug/carp"
  fi
fi
case "$DEVICE" in
  cpu)
    CONFIG="${CONFIG:-configs/train/small.yaml}"; BATCHES="${BATCHES:-4,8}"
    STEPS="${GPU_CHECK_STEPS:-1}"; LOGS=1; MINUTES=2 ;;
  wgpu|gpu)
    DEVICE=wgpu
    CONFIG="${CONFIG:-configs/train/default.yaml}"; BATCHES="${BATCHES:-64,256,1024}"
    STEPS="${GPU_CHECK_STEPS:-3}"; LOGS=4; MINUTES=5 ;;
  *) echo "gpu-check: --device cpu or wgpu" >&2; exit 2 ;;
esac
mkdir -p "$OUT"
t0=$(date +%s)
echo "== gpu-check: device $DEVICE, config $CONFIG, batches $BATCHES, carp $CARP"
echo "host: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
if command -v nvidia-smi >/dev/null; then
  nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader || true
fi
if [ "$DEVICE" = wgpu ] && command -v vulkaninfo >/dev/null; then
  vulkaninfo --summary 2>/dev/null | grep -E "deviceName|driverName|apiVersion" || true
fi

echo "== tiny generated cache ($LOGS log(s) x $MINUTES min)"
if [ ! -f "$OUT/cache/manifest.json" ]; then
  "$CARP" synth --out "$OUT/synth" --logs "$LOGS" --minutes "$MINUTES" --seed 1 >/dev/null
  "$CARP" ingest --data "$OUT/synth/data" --maps "$OUT/synth/maps" --out "$OUT/cache" >/dev/null
  "$CARP" cache build --index "$OUT/cache/index.arrow" --out "$OUT/cache" >/dev/null
fi

# GPU memory: sample nvidia-smi in the background while a probe runs, keep the maximum.
gpu_mem_start() {
  GPU_MEM_PID=""
  if command -v nvidia-smi >/dev/null; then
    nvidia-smi --query-gpu=memory.used --format=csv,noheader,nounits -lms 200 > "$OUT/gpu-mem.log" 2>/dev/null &
    GPU_MEM_PID=$!
  fi
}
gpu_mem_stop() {
  if [ -n "$GPU_MEM_PID" ]; then
    kill "$GPU_MEM_PID" 2>/dev/null || true
    wait "$GPU_MEM_PID" 2>/dev/null || true
    echo "peak GPU memory used: $(sort -n "$OUT/gpu-mem.log" | tail -1) MiB (nvidia-smi, whole GPU)"
  fi
}

rc=0
first=1
IFS=',' read -r -a SIZES <<< "$BATCHES"
if [ "$DEVICE" = cpu ]; then
  # One process: the loss check at the first size, then every size.
  "$CARP" bench --what device --device cpu --config "$CONFIG" --cache "$OUT/cache" \
    --batches "$BATCHES" --steps "$STEPS" --loss-steps 3 || rc=$?
else
  for b in "${SIZES[@]}"; do
    loss_steps=0
    [ $first = 1 ] && loss_steps=3
    first=0
    echo "== batch $b"
    gpu_mem_start
    "$CARP" bench --what device --device "$DEVICE" --config "$CONFIG" --cache "$OUT/cache" \
      --batches "$b" --steps "$STEPS" --loss-steps "$loss_steps" --loss-batch 8 || { r=$?; echo "batch $b failed (exit $r)"; rc=$r; }
    gpu_mem_stop
  done
fi
echo "== gpu-check done in $(( $(date +%s) - t0 )) s (exit $rc)"
exit $rc

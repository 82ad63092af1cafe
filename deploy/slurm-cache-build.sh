#!/usr/bin/env bash
# Partitioned `carp cache build` as a Slurm job array: one array task per partition, then one
# dependent job that merges the parts. Partitions split the work deterministically by log, so the
# merged cache is byte-identical to a single-machine build (SPEC §7).
#
#   sbatch --array=0-15 deploy/slurm-cache-build.sh      # 16 partitions
#   sbatch --dependency=afterok:<jobid> --wrap \
#     'carp cache merge --out $CACHE $(for i in $(seq 0 15); do echo $CACHE.part$i; done)'
#
#SBATCH --job-name=carp-cache
#SBATCH --cpus-per-task=8
#SBATCH --mem=16G
#SBATCH --time=04:00:00
set -euo pipefail
: "${CACHE:?set CACHE to the cache directory (it must already hold index.arrow and maps/ from carp ingest)}"
: "${CONFIG:=configs/cache/default.yaml}"
N="${SLURM_ARRAY_TASK_COUNT:?run as a job array}"
I="${SLURM_ARRAY_TASK_ID:?run as a job array}"
PART="$CACHE.part$I"
mkdir -p "$PART"
# Reruns resume: finished logs are skipped, so a preempted task can simply be requeued.
carp cache build --index "$CACHE/index.arrow" --maps "$CACHE/maps" --config "$CONFIG" \
  --out "$PART" --partition "$I/$N" --threads "${SLURM_CPUS_PER_TASK:-1}"

# Smoke sweep (tests / README): 4 rows of Table abla-rl (no reward DE, no coordinate transform,
# no KNN, full) with tiny steps; runs on a CPU in minutes on the demo cache (scripts/demo.sh).
description: "Smoke: Table abla-rl rows 1, 3, 4, 5 with 30 steps"
base: configs/train/small.yaml
cache: out/demo/cache
maps: out/demo/synth/maps
out: out/sweeps/smoke
train: { max_steps: 30, transition_steps: 30, val_every: 4 }
eval: { max_scenarios: 2, max_batches: 2, one_hz: true }
variants:
  - name: no-reward-de
    set: { training.stage: rl, ablation.reward_displacement: false }
  - name: no-coord-trans
    set: { training.stage: rl, ablation.coord_transform: false }
  - name: no-knn
    set: { training.stage: rl, ablation.knn: false }
  - name: full
    set: { training.stage: rl }

# Table abla-rl (main paper, "Ablation studies on the design choices in RL training"): all 5 rows,
# RL with one design choice switched off per row (reward DE, reward quality = collision + drivable,
# IVM coordinate transform, IVM KNN), then the full CarPlanner (grey row).
# Small model and few steps so it runs on a CPU; the numbers show trends, not the paper's values.
description: "Table abla-rl: design choices in RL training (rows 1-5)"
base: configs/train/small.yaml
cache: out/demo/cache
maps: out/demo/synth/maps
train: { max_steps: 150, transition_steps: 100, val_every: 4 }
eval: { max_scenarios: 8, max_batches: 10, one_hz: true }
variants:
  - name: no-reward-de
    set: { training.stage: rl, ablation.reward_displacement: false }
  - name: no-reward-quality
    set: { training.stage: rl, ablation.reward_collision: false, ablation.reward_drivable: false }
  - name: no-coord-trans
    set: { training.stage: rl, ablation.coord_transform: false }
  - name: no-knn
    set: { training.stage: rl, ablation.knn: false }
  - name: full
    set: { training.stage: rl }

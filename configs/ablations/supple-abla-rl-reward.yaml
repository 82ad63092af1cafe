# Table supple-abla-rl-reward (supplementary, "Vanilla vs. consistent auto-regressive framework
# with different guide reward"): rows 2 (Vanilla, random sample, DE; three seeds as the paper
# averages 3 seeds) and 4 (Consistent, DE). Not reproducible here: row 1 (Vanilla + progress
# reward) and row 3 (Consistent + final-error reward), because the trainer's reward has only the
# displacement, collision and drivable terms (ablation.reward_*), no progress or final-error term.
# Small model and few steps so it runs on a CPU; the numbers show trends, not the paper's values.
description: "Table supple-abla-rl-reward: vanilla vs consistent autoregression with the DE guide reward (rows 2 and 4; rows 1 and 3 need progress / final-error rewards we do not have)"
base: configs/train/small.yaml
cache: out/demo/cache
maps: out/demo/synth/maps
train: { max_steps: 150, transition_steps: 100, val_every: 4 }
eval: { max_scenarios: 8, max_batches: 10, one_hz: true }
variants:
  - name: vanilla-de-seed0
    set: { training.stage: rl, ablation.autoregression: vanilla, training.seed: 0 }
  - name: vanilla-de-seed1
    set: { training.stage: rl, ablation.autoregression: vanilla, training.seed: 1 }
  - name: vanilla-de-seed2
    set: { training.stage: rl, ablation.autoregression: vanilla, training.seed: 2 }
  - name: consistent-de
    set: { training.stage: rl, ablation.autoregression: consistent }

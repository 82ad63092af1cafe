# Table supple-abla-rl-tm (supplementary, "Reactive vs. non-reactive transition model"):
# NOT REPRODUCIBLE. Row 1 needs a reactive transition model (agents predicted step by step in
# response to the ego, relative pose encoding backbone); carp trains only the paper's
# non-reactive transition model (agents' futures from s_0), and there is no config key to switch.
# This file runs only row 2 (non-reactive, the full CarPlanner) as the reference value.
# Small model and few steps so it runs on a CPU; the numbers show trends, not the paper's values.
description: "Table supple-abla-rl-tm: row 2 only (non-reactive transition model); row 1 needs a reactive transition model, which carp does not implement"
base: configs/train/small.yaml
cache: out/demo/cache
maps: out/demo/synth/maps
train: { max_steps: 150, transition_steps: 100, val_every: 4 }
eval: { max_scenarios: 8, max_batches: 10, one_hz: true }
variants:
  - name: non-reactive
    set: { training.stage: rl }

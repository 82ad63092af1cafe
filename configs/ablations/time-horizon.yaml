# Figure supple-time-horizon (supplementary, "Performance of different training time horizons"):
# the training-horizon axis, RL with rollouts of 1, 3, 5 and 8 s (ablation.horizon in steps of
# the 1 s training grid, features.future_steps = 8). The testing-horizon axis is not reproduced:
# the closed-loop evaluation always follows the planner's full trajectory.
# Small model and few steps so it runs on a CPU; the numbers show trends, not the paper's values.
description: "Figure supple-time-horizon: RL trained with horizons 1, 3, 5, 8 s (training axis only; CLS-NR at the full test horizon)"
base: configs/train/small.yaml
cache: out/demo/cache
maps: out/demo/synth/maps
train: { max_steps: 150, transition_steps: 100, val_every: 4 }
eval: { max_scenarios: 8, max_batches: 10, one_hz: true }
variants:
  - name: rl
    set: { training.stage: rl }
grid:
  ablation.horizon: [1, 3, 5, 8]

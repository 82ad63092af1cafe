# CPU recipe (scripts/reproduce-cpu.sh), stage 2a: imitation-learning planner on 2 cores.
# `init_from` (appended by the script) is the transition model of cpu-transition.yaml (stage 1).
model:
  d_model: 64
  layers: 1
  transition_layers: 2   # the transition model of cpu-transition.yaml
  heads: 4
  dropout: 0.1
  # Post-processes of the transition model's predictions (docs/planner-diagnostics.md, "Followers
  # kept behind their leaders"): every consumer (IL's frozen predictions, PPO's rewards, the rule
  # selector) sees followers kept behind their leaders and vehicles moved onto their lanes. On since
  # run8: over 252 held-out scenarios IL +0.056 and RL +0.038 CLS-NR against the same recipe without
  # them, both significant (docs/cpu-recipe-results.md, "run8").
  leader_clamp: true
  lane_snap: true
training:
  lanes: 2              # the step's loss parts on both cores (bit-identical on 1 or 2 threads)
  stage: il
  batch_size: 16
  lr: 1.0e-3
  epochs: 6
  max_steps: 0          # 0 = as many as `epochs` take
  checkpoint_every: 200
  seed: 0

# CPU recipe variant (scripts/reproduce-cpu.sh, RULES=1): as cpu-rl.yaml (PPO from the same IL
# planner) with the rule selector's quality terms in the reward: a collision counts only when the
# ego is at fault (the devkit's classes; the expert's own future overlaps a *predicted* agent in
# ~20 % of samples, mostly not at fault), and entering a red connector costs -1 like a collision.
# Not in the paper; the paper's reward is cpu-rl.yaml's.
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
  stage: rl
  batch_size: 16
  lr: 1.0e-4
  epochs: 100
  max_steps: 400
  checkpoint_every: 200
  seed: 0
  rl_il_weight: 10.0
ppo:
  value_detach: true
  value_warmup_steps: 100
ablation:
  reward_collision_at_fault: true
  reward_red_light: true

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

# CPU recipe (scripts/reproduce-cpu.sh), stage 2b: PPO fine-tuning of the IL planner (`init_from`,
# the IL run's last checkpoint, is appended by the script; its transition model stays frozen).
# At CPU scale PPO from a random generator did not learn to drive in 600 steps (CLS-NR 0.159 against
# IL 0.512 / CV 0.529, docs/planner-diagnostics.md), so the recipe starts PPO from IL; lr 1e-4 (the
# paper's) keeps it near the IL policy.
# Three settings the paper does not name (docs/planner-diagnostics.md, "Critic warm-up"): the value
# head starts untrained and its loss (weight 3, returns in metres) was ~25x the policy term through
# the shared decoder, so it reads a gradient-stopped decoder output and trains alone for the first
# 100 steps; and the IL loss (weight 10) stays on beside PPO as an anchor: without it the sampled
# rollouts leave the drivable area 4-8x more often in the second epoch.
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

# CPU recipe (scripts/reproduce-cpu.sh), stage 1: the non-reactive transition model on 2 cores.
# Two encoder layers (`transition_layers`; the planner keeps one): at 6,400 steps agent ADE 1.19 m
# (constant-velocity agents 2.38 m); the expert's logged future runs into its predicted agents at
# fault in 1.6 % of held-out samples on an AVX2 box (4.1 % on an AVX-512 one), against 4.1 % for one
# layer (docs/planner-diagnostics.md, "Two encoder layers"). Those are the first 320 held-out
# samples, two logs: over 10 logs this config's model overlaps the expert in 9.4 %, 4.7 % at fault
# ("The warm restart inside the recipe"). The model section must equal the planner configs'
# (cpu-il.yaml, cpu-rl*.yaml): stage 2 loads this checkpoint into the same planner.
model:
  d_model: 64
  layers: 1
  transition_layers: 2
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
  stage: transition
  batch_size: 16
  lr: 1.0e-3
  epochs: 60
  max_steps: 6400       # the script's TM_STEPS
  plateau_patience: 1
  checkpoint_every: 200
  seed: 0

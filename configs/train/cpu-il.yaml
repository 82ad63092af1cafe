# CPU recipe (scripts/reproduce-cpu.sh), stage 2a: imitation-learning planner on 2 cores.
# The transition model (stage 1) is trained first by `carp train --transition-steps`.
model:
  d_model: 64
  layers: 1
  heads: 4
  dropout: 0.1
training:
  stage: il
  batch_size: 16
  lr: 1.0e-3
  epochs: 6
  max_steps: 0          # 0 = as many as `epochs` take
  checkpoint_every: 200
  seed: 0

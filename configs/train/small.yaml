# CPU smoke configuration: small model, small batches, a few hundred steps.
model:
  d_model: 64
  layers: 1
  heads: 4
  dropout: 0.1
training:
  lanes: 2              # the step's loss parts on both cores (bit-identical on 1 or 2 threads)
  stage: rl
  batch_size: 16
  lr: 3.0e-4           # RL at 1e-3 collapsed for ~100 steps on generated data; IL trains well at 1e-3 too
  epochs: 4
  max_steps: 300
  checkpoint_every: 100
  seed: 0

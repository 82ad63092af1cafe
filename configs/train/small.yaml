# CPU smoke configuration: small model, small batches, a few hundred steps.
model:
  d_model: 64
  layers: 1
  heads: 4
  dropout: 0.1
training:
  stage: rl
  batch_size: 16
  lr: 1.0e-3
  epochs: 4
  max_steps: 300
  checkpoint_every: 100
  seed: 0

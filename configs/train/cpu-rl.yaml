# CPU recipe (scripts/reproduce-cpu.sh), stage 2b: PPO planner from the IL run's frozen
# transition model (`init_from` is appended by the script). lr 3e-4: at 1e-3 PPO's value loss
# spiked and the rollouts collapsed for ~100 steps on generated data.
model:
  d_model: 64
  layers: 1
  heads: 4
  dropout: 0.1
training:
  stage: rl
  batch_size: 16
  lr: 3.0e-4
  epochs: 100
  max_steps: 600
  checkpoint_every: 200
  seed: 0

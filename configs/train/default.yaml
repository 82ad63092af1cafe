# CarPlanner paper configuration (section 4 "Implementation details", supplementary Table "param").
model:
  d_model: 256
  layers: 3
  transition_layers: 0  # the transition model's encoder layers, 0 = `layers` (not in the paper)
  heads: 8
  dropout: 0.1
  ff_mult: 4
  log_std_min: -5.0
  log_std_max: 0.0      # not in the paper: caps the policy std at one action unit (5 m, 1 m, 0.2 rad)
training:
  stage: rl            # transition | il | rl
  batch_size: 64
  lr: 1.0e-4           # AdamW
  weight_decay: 1.0e-2
  adam_eps: 1.0e-8
  beta1: 0.9
  beta2: 0.999
  plateau_patience: 0  # reduce-on-plateau on the validation loss
  plateau_factor: 0.3
  min_lr: 1.0e-8
  epochs: 50
  max_steps: 0         # 0 = no limit
  seed: 0
  init_from: null      # stage 2: checkpoint of the stage-1 transition model
  checkpoint_every: 1000
  selector_weight: 1.0
  il_weight: 1.0
  rl_il_weight: 0.0    # IL loss added to PPO in the RL stage (0 = PPO alone, the paper's text)
  side_task_weight: 1.0
  grad_clip_norm: 0.0  # per-parameter gradient norm clip, 0 = off (the paper names none)
  lanes: 2  # CPU: the step's loss parts on both cores, chunks halved per lane (paper size 1.5-1.6x, peak RSS 1.9 GiB); wgpu: always 1
ppo:
  gamma: 0.1
  gae_lambda: 0.9
  clip: 0.2
  value_weight: 3.0
  policy_weight: 100.0
  entropy_weight: 0.001
  update_interval: 8   # pi_old refresh interval I
  normalize_advantages: true
  # Not in the paper (off = its shared trunk, no warm-up): the value head reads a
  # gradient-stopped decoder output, and the first n PPO steps train only the value head.
  value_detach: false
  value_warmup_steps: 0
ablation:
  reward_displacement: true
  reward_collision: true
  reward_drivable: true
  # Not in the paper (off = its reward): count only at-fault collisions (the devkit's classes)
  # and add -1 for entering a red connector past its stop line, as the rule selector does.
  reward_collision_at_fault: false
  reward_red_light: false
  coord_transform: true
  knn: true
  mode_dropout: true
  mode_dropout_prob: 0.1
  selector_side_task: true
  ego_history_dropout: false
  ego_history_dropout_prob: 0.5
  backbone_sharing: false
  mode_type: lon_lat   # lon | lon_lat
  autoregression: consistent  # consistent | vanilla
  horizon: 8
  # Rule-augmented selector at inference (PDM-Closed's terms beside progress and comfort);
  # the paper names safety, progress and comfort only. Off = the (5 progress + 2 comfort)/7 score.
  rule_ttc: true
  rule_speed_limit: true
  # Closed loop: the selected plan re-timed along its path so its speed rises from the ego's
  # at <= 2 m/s^2 (the devkit's comfort bound is 2.40); 0 = the model's plan as it is.
  plan_max_accel: 2.0

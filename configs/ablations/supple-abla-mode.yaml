# Table supple-abla-mode (supplementary, "Effect of different mode representations"): all 6 rows,
# IL then RL, each Vanilla / Consistent Lon / Consistent Lon-Lat. As in the paper, ego-history
# dropout and backbone sharing only for IL, and no mode dropout for Lon modes; for the vanilla
# rows the mode keys do not apply (left at the base values).
# Small model and few steps so it runs on a CPU; the numbers show trends, not the paper's values.
description: "Table supple-abla-mode: vanilla vs consistent Lon vs consistent Lon-Lat under IL and RL (rows 1-6)"
base: configs/train/small.yaml
cache: out/demo/cache
maps: out/demo/synth/maps
train: { max_steps: 150, transition_steps: 100, val_every: 4 }
eval: { max_scenarios: 8, max_batches: 10, one_hz: true }
variants:
  - name: il-vanilla
    set: { training.stage: il, ablation.autoregression: vanilla, ablation.ego_history_dropout: true }
  - name: il-lon
    set: { training.stage: il, ablation.mode_type: lon, ablation.mode_dropout: false, ablation.selector_side_task: true, ablation.ego_history_dropout: true, ablation.backbone_sharing: true }
  - name: il-lon-lat
    set: { training.stage: il, ablation.mode_type: lon_lat, ablation.mode_dropout: true, ablation.selector_side_task: true, ablation.ego_history_dropout: true, ablation.backbone_sharing: true }
  - name: rl-vanilla
    set: { training.stage: rl, ablation.autoregression: vanilla, ablation.ego_history_dropout: false }
  - name: rl-lon
    set: { training.stage: rl, ablation.mode_type: lon, ablation.mode_dropout: false, ablation.selector_side_task: true, ablation.ego_history_dropout: false, ablation.backbone_sharing: false }
  - name: rl-lon-lat
    set: { training.stage: rl, ablation.mode_type: lon_lat, ablation.mode_dropout: true, ablation.selector_side_task: true, ablation.ego_history_dropout: false, ablation.backbone_sharing: false }

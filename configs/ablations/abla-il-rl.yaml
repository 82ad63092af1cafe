# Table abla-il-rl (main paper, "Effect of different components on IL and RL loss"): all 10 rows,
# IL rows 1-5 then RL rows 6-10, adding in turn mode dropout, selector side task, ego-history
# dropout and backbone sharing (grey rows: il-md-st-ehd-bs and rl-md-st).
# Small model and few steps so it runs on a CPU; the numbers show trends, not the paper's values.
description: "Table abla-il-rl: mode dropout, selector side task, ego-history dropout, backbone sharing under IL and RL (rows 1-10)"
base: configs/train/small.yaml
cache: out/demo/cache
maps: out/demo/synth/maps
train: { max_steps: 150, transition_steps: 100, val_every: 4 }
eval: { max_scenarios: 8, max_batches: 10, one_hz: true }
variants:
  - name: il-none
    set: { training.stage: il, ablation.mode_dropout: false, ablation.selector_side_task: false, ablation.ego_history_dropout: false, ablation.backbone_sharing: false }
  - name: il-md
    set: { training.stage: il, ablation.mode_dropout: true, ablation.selector_side_task: false, ablation.ego_history_dropout: false, ablation.backbone_sharing: false }
  - name: il-md-st
    set: { training.stage: il, ablation.mode_dropout: true, ablation.selector_side_task: true, ablation.ego_history_dropout: false, ablation.backbone_sharing: false }
  - name: il-md-st-ehd
    set: { training.stage: il, ablation.mode_dropout: true, ablation.selector_side_task: true, ablation.ego_history_dropout: true, ablation.backbone_sharing: false }
  - name: il-md-st-ehd-bs
    set: { training.stage: il, ablation.mode_dropout: true, ablation.selector_side_task: true, ablation.ego_history_dropout: true, ablation.backbone_sharing: true }
  - name: rl-none
    set: { training.stage: rl, ablation.mode_dropout: false, ablation.selector_side_task: false, ablation.ego_history_dropout: false, ablation.backbone_sharing: false }
  - name: rl-md
    set: { training.stage: rl, ablation.mode_dropout: true, ablation.selector_side_task: false, ablation.ego_history_dropout: false, ablation.backbone_sharing: false }
  - name: rl-md-st
    set: { training.stage: rl, ablation.mode_dropout: true, ablation.selector_side_task: true, ablation.ego_history_dropout: false, ablation.backbone_sharing: false }
  - name: rl-md-st-ehd
    set: { training.stage: rl, ablation.mode_dropout: true, ablation.selector_side_task: true, ablation.ego_history_dropout: true, ablation.backbone_sharing: false }
  - name: rl-md-st-ehd-bs
    set: { training.stage: rl, ablation.mode_dropout: true, ablation.selector_side_task: true, ablation.ego_history_dropout: true, ablation.backbone_sharing: true }

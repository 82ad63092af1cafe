# Table supple-abla-diff-loss (supplementary, "Comparison with different loss types and
# supervision signals"): rows IL DE (row 1), RL DE (row 5) and RL DE + Col + Area (row 6).
# Not reproducible here: IL rows 2-4 (Col and/or Area as differentiable IL losses), because the
# trainer's IL loss is L1 to the expert only; the Col/Area switches (ablation.reward_collision,
# ablation.reward_drivable) act on the RL reward. The open-loop Col/Area mean [min, max] columns
# are not in the sweep table: `carp eval open-loop` on OUT/<variant> reports the candidate-set
# collision and drivable-area rates (SPEC §6).
# Small model and few steps so it runs on a CPU; the numbers show trends, not the paper's values.
description: "Table supple-abla-diff-loss: IL with DE vs RL with DE and with DE + Col + Area (rows 1, 5, 6; differentiable Col/Area IL losses not implemented)"
base: configs/train/small.yaml
cache: out/demo/cache
maps: out/demo/synth/maps
train: { max_steps: 150, transition_steps: 100, val_every: 4 }
eval: { max_scenarios: 8, max_batches: 10, one_hz: true }
variants:
  - name: il-de
    set: { training.stage: il, ablation.ego_history_dropout: true, ablation.backbone_sharing: true }
  - name: rl-de
    set: { training.stage: rl, ablation.reward_collision: false, ablation.reward_drivable: false }
  - name: rl-de-col-area
    set: { training.stage: rl, ablation.reward_collision: true, ablation.reward_drivable: true }

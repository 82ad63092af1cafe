# Table consistency (supplementary, "Comparison for consistency"): rows Vanilla RL, Consistent IL
# and Consistent RL (the PLUTO row is another planner). The CLS-NR column is in results.md; the
# consistent-ratio columns (Lat, Lon) are not in the sweep table: run
# `carp eval open-loop` on each variant folder OUT/<variant>, which reports the lateral and
# longitudinal mode-consistency ratios (SPEC §6).
# Small model and few steps so it runs on a CPU; the numbers show trends, not the paper's values.
description: "Table consistency: vanilla RL, consistent IL, consistent RL (CLS-NR here; consistency ratios via carp eval open-loop)"
base: configs/train/small.yaml
cache: out/demo/cache
maps: out/demo/synth/maps
train: { max_steps: 150, transition_steps: 100, val_every: 4 }
eval: { max_scenarios: 8, max_batches: 10, one_hz: true }
variants:
  - name: vanilla-rl
    set: { training.stage: rl, ablation.autoregression: vanilla }
  - name: consistent-il
    set: { training.stage: il, ablation.ego_history_dropout: true, ablation.backbone_sharing: true }
  - name: consistent-rl
    set: { training.stage: rl }

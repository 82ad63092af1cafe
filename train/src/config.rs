//! Training configuration (YAML via serde-saphyr): model, optimiser, PPO and every ablation switch
//! of the CarPlanner paper. Unknown keys are rejected so a typo in a sweep never goes unnoticed.

use carp_features::FeatureConfig;
use serde::{Deserialize, Serialize};

use crate::error::{Result, TrainError};

/// Which part of Algorithm 1 a run trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Step 1: the non-reactive transition model.
    Transition,
    /// Step 2 with imitation learning for the generator.
    Il,
    /// Step 2 with PPO for the generator.
    Rl,
}

/// Mode representation (supplementary "Effect of Mode Representation").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModeType {
    /// Longitudinal-only modes (N_lon modes, no route query).
    Lon,
    /// Lateral (route) x longitudinal modes (N_lat * N_lon).
    LonLat,
}

/// Autoregression flavour (supplementary "Vanilla vs. consistent").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Autoregression {
    /// The policy is conditioned on a consistent mode c.
    Consistent,
    /// No mode: one learned query, multi-modality from sampling.
    Vanilla,
}

/// Model architecture (paper Table "param").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    /// Feature dimension D.
    pub d_model: usize,
    /// Transformer layers (encoder and decoders).
    pub layers: usize,
    /// Encoder layers of the transition model alone (0 = `layers`). The frozen transition model
    /// is trained once and only run forward in stage 2, so it can be deeper than the planner at
    /// little cost there; on generated data two layers halved its at-fault overlaps with the
    /// expert (`docs/planner-diagnostics.md`, "Two encoder layers"). Not in the paper.
    #[serde(skip_serializing_if = "is_zero")]
    pub transition_layers: usize,
    /// Attention heads.
    pub heads: usize,
    /// Dropout of the Transformer layers.
    pub dropout: f64,
    /// Feed-forward width as a multiple of D.
    pub ff_mult: usize,
    /// Lower clamp of the policy log-std (raw, in units of the generator's ACTION_SCALE).
    pub log_std_min: f64,
    /// Upper clamp of the policy log-std (raw; 0 = at most one action unit: 5 m, 1 m, 0.2 rad per
    /// step). Not in the paper; with 2, PPO let the std drift up until the sampled rollouts collapsed.
    pub log_std_max: f64,
    /// Give the lane encoders each lane's traffic light also as three indicators (green,
    /// yellow, red) beside the stored code (0 green, 1 yellow, 2 red, 3 unknown), which a
    /// linear layer otherwise reads as a magnitude with yellow between green and red. Every
    /// backbone of the planner, the transition model's included, so stage 2 must match stage 1.
    /// Not in the paper (`docs/planner-diagnostics.md`, "Light cues").
    #[serde(skip_serializing_if = "is_false")]
    pub light_one_hot: bool,
    /// The transition model's agent points also carry each agent's light ahead and the scene's
    /// yellow cue ([`crate::agent_light`]), so it need not learn which light governs which agent
    /// through attention. Changes the transition model's shapes, so stage 2 must match stage 1.
    /// Not in the paper (`docs/planner-diagnostics.md`).
    #[serde(skip_serializing_if = "is_false")]
    pub agent_light: bool,
    /// The transition model's predictions keep each follower behind its leader
    /// ([`crate::leader_clamp`]): a post-process on the predictions every consumer sees (the
    /// stage-1 loss reads the raw ones), so it may be switched on for a trained model. Not in
    /// the paper (`docs/planner-diagnostics.md`).
    #[serde(skip_serializing_if = "is_false")]
    pub leader_clamp: bool,
    /// The transition model's predicted vehicles are moved sideways onto the nearest agreeing
    /// lane centre line ([`crate::lane_snap`]): a post-process like `leader_clamp` (applied
    /// before it), so it may be switched on for a trained model. Not in the paper.
    #[serde(skip_serializing_if = "is_false")]
    pub lane_snap: bool,
}

fn is_false(b: &bool) -> bool {
    !*b
}

fn is_zero_f64(x: &f64) -> bool {
    *x == 0.0
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

impl ModelConfig {
    /// Encoder layers of the transition model: `transition_layers`, or `layers` when that is 0.
    pub fn transition_encoder_layers(&self) -> usize {
        if self.transition_layers == 0 {
            self.layers
        } else {
            self.transition_layers
        }
    }
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            d_model: 256,
            layers: 3,
            transition_layers: 0,
            heads: 8,
            dropout: 0.1,
            ff_mult: 4,
            log_std_min: -5.0,
            log_std_max: 0.0,
            light_one_hot: false,
            agent_light: false,
            leader_clamp: false,
            lane_snap: false,
        }
    }
}

/// Optimisation and run control.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainingConfig {
    /// Stage of Algorithm 1.
    pub stage: Stage,
    /// Samples per batch.
    pub batch_size: usize,
    /// Initial learning rate (AdamW).
    pub lr: f64,
    /// AdamW weight decay (PyTorch default 1e-2; burn's default differs).
    pub weight_decay: f64,
    /// AdamW epsilon (PyTorch default 1e-8; burn's default differs).
    pub adam_eps: f64,
    /// AdamW beta1.
    pub beta1: f64,
    /// AdamW beta2.
    pub beta2: f64,
    /// Reduce-on-plateau patience in epochs.
    pub plateau_patience: usize,
    /// Reduce-on-plateau factor.
    pub plateau_factor: f64,
    /// Lowest learning rate the plateau scheduler goes to.
    pub min_lr: f64,
    /// Epochs.
    pub epochs: usize,
    /// Stop after this many optimiser steps (0 = no limit).
    pub max_steps: u64,
    /// Seed of every random choice (init, dropout, sampling).
    pub seed: u64,
    /// Checkpoint (folder or `model.bpk`) to initialise from; stage 2 needs the stage-1 transition model.
    pub init_from: Option<String>,
    /// Save a checkpoint every n steps (0 = only at epoch ends).
    pub checkpoint_every: u64,
    /// Weight of the selector loss.
    pub selector_weight: f64,
    /// Weight of the IL generator loss.
    pub il_weight: f64,
    /// Weight of the IL generator loss added to PPO in the RL stage, which anchors the policy
    /// to the expert while it explores; 0 = PPO alone (the paper's text; its table lists an IL
    /// weight of 1 without saying which stage uses it).
    pub rl_il_weight: f64,
    /// Weight of the selector side task relative to the cross-entropy.
    pub side_task_weight: f64,
    /// Clip each parameter's gradient to this L2 norm before the AdamW step (0 = off, as the
    /// paper, which names none).
    pub grad_clip_norm: f64,
    /// Lanes of a step on the CPU (`flex`) device, 1 or 2: with 2 (the default) the step's loss
    /// parts (and the RL rollout's two halves) run on two threads, one per core (1.3-1.6x), each
    /// lane with half the sample chunks of one lane so two graphs alive at once cost the memory
    /// of one; 1 runs them one after another. Accelerators always run one lane. The result does
    /// not depend on the thread count, but does on this.
    pub lanes: usize,
    /// Weight of the transition stage's overlap term beside its L1: how deep the predicted
    /// agents run into the logged expert's box ([`crate::model::transition::expert_overlap_sum`],
    /// zero at the logged futures). 0 = the paper's L1 alone (not written then, so older
    /// configs keep their hash).
    #[serde(skip_serializing_if = "is_zero_f64")]
    pub transition_overlap_weight: f64,
    /// Share of the transition stage's training samples mirrored across the anchor frame's x
    /// axis ([`crate::augment`]): more varied scenes from the same logs. 0 = none (not written
    /// then, so older configs keep their hash); the planner stages refuse it (their rewards and
    /// routes read the map in the location frame).
    #[serde(skip_serializing_if = "is_zero_f64")]
    pub mirror_prob: f64,
}

impl Default for TrainingConfig {
    fn default() -> Self {
        Self {
            stage: Stage::Rl,
            batch_size: 64,
            lr: 1e-4,
            weight_decay: 1e-2,
            adam_eps: 1e-8,
            beta1: 0.9,
            beta2: 0.999,
            plateau_patience: 0,
            plateau_factor: 0.3,
            min_lr: 1e-8,
            epochs: 50,
            max_steps: 0,
            seed: 0,
            init_from: None,
            checkpoint_every: 1000,
            selector_weight: 1.0,
            il_weight: 1.0,
            rl_il_weight: 0.0,
            side_task_weight: 1.0,
            grad_clip_norm: 0.0,
            lanes: 2,
            transition_overlap_weight: 0.0,
            mirror_prob: 0.0,
        }
    }
}

/// PPO hyper-parameters (paper Table "param").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Discount gamma.
    pub gamma: f64,
    /// GAE lambda.
    pub gae_lambda: f64,
    /// Ratio clip range epsilon.
    pub clip: f64,
    /// Value loss weight.
    pub value_weight: f64,
    /// Policy loss weight.
    pub policy_weight: f64,
    /// Entropy bonus weight.
    pub entropy_weight: f64,
    /// pi_old refresh interval I (steps).
    pub update_interval: u64,
    /// Normalise advantages per batch (zero mean, unit std) as common PPO implementations do;
    /// the paper does not say.
    pub normalize_advantages: bool,
    /// The value head reads a gradient-stopped copy of the decoder output, so the value loss
    /// (weight 3 on returns in metres, ~25x the policy term from an IL start) trains only the
    /// value head and cannot move the policy's features; the paper shares them (false).
    pub value_detach: bool,
    /// First n PPO steps train only the value head (policy, selector and trunk frozen), so the
    /// advantages are not noise when the policy starts moving; 0 = off (the paper names none).
    pub value_warmup_steps: u64,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            gamma: 0.1,
            gae_lambda: 0.9,
            clip: 0.2,
            value_weight: 3.0,
            policy_weight: 100.0,
            entropy_weight: 0.001,
            update_interval: 8,
            normalize_advantages: true,
            value_detach: false,
            value_warmup_steps: 0,
        }
    }
}

/// Every ablation switch of the paper (Tables 3-4 and the supplementary tables).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AblationConfig {
    /// Reward term: negative displacement error to the expert.
    pub reward_displacement: bool,
    /// Reward term: -1 on collision with predicted agents.
    pub reward_collision: bool,
    /// Reward term: -1 when leaving the drivable area.
    pub reward_drivable: bool,
    /// Collision term counts only collisions the ego is at fault for (the devkit's classes, as
    /// the rule selector's gate); off = any overlap with a predicted agent (the paper).
    pub reward_collision_at_fault: bool,
    /// Reward term: -1 when the front bumper enters a red connector past its stop line (the
    /// rule selector's red-light gate); not in the paper.
    pub reward_red_light: bool,
    /// IVM coordinate transform to the current ego pose.
    pub coord_transform: bool,
    /// IVM K-nearest selection of agents and map elements.
    pub knn: bool,
    /// Mode dropout (randomly mask routes in the queries during training).
    pub mode_dropout: bool,
    /// Probability of dropping a sample's route information.
    pub mode_dropout_prob: f64,
    /// Selector side task (L1 regression of the ego trajectory).
    pub selector_side_task: bool,
    /// Ego-history dropout (mask ego history and current velocity during training).
    pub ego_history_dropout: bool,
    /// Probability of ego-history dropout per sample.
    pub ego_history_dropout_prob: f64,
    /// Generator reuses the selector's encoders.
    pub backbone_sharing: bool,
    /// Lon or Lon-Lat modes.
    pub mode_type: ModeType,
    /// Vanilla or consistent autoregression.
    pub autoregression: Autoregression,
    /// Rollout horizon in training-grid steps (<= T).
    pub horizon: usize,
    /// Rule-augmented selector (inference only): score time to collision (PDM weight 5).
    pub rule_ttc: bool,
    /// Rule-augmented selector (inference only): score speed-limit compliance (PDM weight 4).
    pub rule_speed_limit: bool,
    /// Closed loop (inference only): the selected plan is re-timed along its path so its speed
    /// rises from the ego's by at most this many m/s² (the devkit's comfort bound is 2.40);
    /// 0 passes the plan through as the model made it. Not in the paper. Left out of the YAML
    /// and the run hash at its default, so runs trained before the key existed still resume.
    #[serde(skip_serializing_if = "is_default_plan_max_accel")]
    pub plan_max_accel: f64,
}

/// Default of [`AblationConfig::plan_max_accel`], m/s².
pub const DEFAULT_PLAN_MAX_ACCEL: f64 = 2.0;

fn is_default_plan_max_accel(v: &f64) -> bool {
    *v == DEFAULT_PLAN_MAX_ACCEL
}

impl Default for AblationConfig {
    fn default() -> Self {
        Self {
            reward_displacement: true,
            reward_collision: true,
            reward_drivable: true,
            reward_collision_at_fault: false,
            reward_red_light: false,
            coord_transform: true,
            knn: true,
            mode_dropout: true,
            mode_dropout_prob: 0.1,
            selector_side_task: true,
            ego_history_dropout: false,
            ego_history_dropout_prob: 0.5,
            backbone_sharing: false,
            mode_type: ModeType::LonLat,
            autoregression: Autoregression::Consistent,
            horizon: 8,
            rule_ttc: true,
            rule_speed_limit: true,
            plan_max_accel: DEFAULT_PLAN_MAX_ACCEL,
        }
    }
}

/// The whole training configuration, one YAML file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Architecture.
    pub model: ModelConfig,
    /// Optimisation.
    pub training: TrainingConfig,
    /// PPO.
    pub ppo: PpoConfig,
    /// Ablation switches.
    pub ablation: AblationConfig,
    /// Feature config the batches were built with (tensor shapes).
    pub features: FeatureConfig,
}

impl TrainConfig {
    /// Parses and validates a YAML string; `origin` names the source in errors.
    pub fn from_yaml(text: &str, origin: &str) -> Result<Self> {
        let cfg: TrainConfig = serde_saphyr::from_str(text).map_err(|e| TrainError::Config {
            path: origin.to_string(),
            message: e.to_string(),
        })?;
        cfg.validate().map_err(|message| TrainError::Config {
            path: origin.to_string(),
            message,
        })?;
        Ok(cfg)
    }

    /// Reads, parses and validates a YAML file.
    pub fn from_file(path: &std::path::Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| TrainError::io(path, e))?;
        Self::from_yaml(&text, &path.display().to_string())
    }

    /// Serialises to YAML (written next to checkpoints).
    pub fn to_yaml(&self) -> String {
        serde_saphyr::to_string(self).unwrap_or_default()
    }

    /// Checks value ranges; the message names the offending key.
    pub fn validate(&self) -> std::result::Result<(), String> {
        let m = &self.model;
        let t = &self.training;
        let p = &self.ppo;
        let a = &self.ablation;
        self.features.validate()?;
        if m.d_model == 0 || m.heads == 0 || !m.d_model.is_multiple_of(m.heads) {
            return Err(format!(
                "`model.d_model` ({}) must be a positive multiple of `model.heads` ({})",
                m.d_model, m.heads
            ));
        }
        if m.layers == 0 || m.ff_mult == 0 {
            return Err("`model.layers` and `model.ff_mult` must be > 0".into());
        }
        if !(1..=2).contains(&self.training.lanes) {
            return Err(format!(
                "`training.lanes` must be 1 or 2, got {}",
                self.training.lanes
            ));
        }
        if self.training.grad_clip_norm.is_nan() || self.training.grad_clip_norm < 0.0 {
            return Err(format!(
                "`training.grad_clip_norm` must be >= 0 (0 = off), got {}",
                self.training.grad_clip_norm
            ));
        }
        if !(0.0..1.0).contains(&m.dropout) {
            return Err(format!(
                "`model.dropout` must be in [0, 1), got {}",
                m.dropout
            ));
        }
        if m.log_std_min >= m.log_std_max {
            return Err("`model.log_std_min` must be below `model.log_std_max`".into());
        }
        if t.batch_size == 0 {
            return Err("`training.batch_size` must be > 0".into());
        }
        for (k, v) in [("training.lr", t.lr), ("training.adam_eps", t.adam_eps)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("`{k}` must be a positive number, got {v}"));
            }
        }
        for (k, v) in [
            ("training.plateau_factor", t.plateau_factor),
            ("training.beta1", t.beta1),
            ("training.beta2", t.beta2),
            ("ppo.gamma", p.gamma),
            ("ppo.gae_lambda", p.gae_lambda),
            ("training.mirror_prob", t.mirror_prob),
            ("ablation.mode_dropout_prob", a.mode_dropout_prob),
            (
                "ablation.ego_history_dropout_prob",
                a.ego_history_dropout_prob,
            ),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("`{k}` must be in [0, 1], got {v}"));
            }
        }
        for (k, v) in [
            ("training.weight_decay", t.weight_decay),
            ("training.min_lr", t.min_lr),
            ("training.selector_weight", t.selector_weight),
            ("training.il_weight", t.il_weight),
            ("training.rl_il_weight", t.rl_il_weight),
            (
                "training.transition_overlap_weight",
                t.transition_overlap_weight,
            ),
            ("training.side_task_weight", t.side_task_weight),
            ("ppo.clip", p.clip),
            ("ppo.value_weight", p.value_weight),
            ("ppo.policy_weight", p.policy_weight),
            ("ppo.entropy_weight", p.entropy_weight),
            ("ablation.plan_max_accel", a.plan_max_accel),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("`{k}` must be a non-negative number, got {v}"));
            }
        }
        if t.mirror_prob > 0.0 && t.stage != Stage::Transition {
            return Err(format!(
                "`training.mirror_prob` applies to the transition stage only (stage {:?}), got {}",
                t.stage, t.mirror_prob
            ));
        }
        if p.update_interval == 0 {
            return Err("`ppo.update_interval` must be > 0".into());
        }
        if a.horizon == 0 || a.horizon > self.features.future_steps {
            return Err(format!(
                "`ablation.horizon` must be in 1..={} (features.future_steps), got {}",
                self.features.future_steps, a.horizon
            ));
        }
        Ok(())
    }

    /// Number of modes the selector scores (N_lat * N_lon or N_lon).
    pub fn num_modes(&self) -> usize {
        match self.ablation.mode_type {
            ModeType::LonLat => self.features.num_routes * self.features.num_lon_modes,
            ModeType::Lon => self.features.num_lon_modes,
        }
    }

    /// Stable hash of what determines the numbers of a run (FNV-1a of the canonical JSON),
    /// ignoring run-control keys (epochs, max_steps, checkpoint_every) so a run can be extended,
    /// and the inference-only `plan_max_accel`, which training never reads.
    pub fn hash_hex(&self) -> String {
        let mut c = self.clone();
        c.training.epochs = 0;
        c.training.max_steps = 0;
        c.training.checkpoint_every = 0;
        c.ablation.plan_max_accel = DEFAULT_PLAN_MAX_ACCEL;
        let json = serde_json::to_string(&c).unwrap_or_default();
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for b in json.bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
        format!("{h:016x}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn transition_layers_default_to_layers_and_leave_old_hashes_alone() {
        let mut c = TrainConfig::default();
        assert_eq!(c.model.transition_encoder_layers(), 3);
        // Unset (0), the key is not written, so configs and run hashes from before it existed
        // are unchanged (a resumed run compares hashes).
        assert!(!c.to_yaml().contains("transition_layers"));
        let before = c.hash_hex();
        c.model.transition_layers = 2;
        assert_eq!(c.model.transition_encoder_layers(), 2);
        assert_ne!(c.hash_hex(), before);
        let back = TrainConfig::from_yaml(&c.to_yaml(), "t").unwrap();
        assert_eq!(back.model.transition_layers, 2);
    }

    #[test]
    fn light_one_hot_is_off_by_default_and_leaves_old_hashes_alone() {
        let mut c = TrainConfig::default();
        assert!(!c.model.light_one_hot);
        assert!(!c.to_yaml().contains("light_one_hot"));
        let before = c.hash_hex();
        c.model.light_one_hot = true;
        assert_ne!(c.hash_hex(), before);
        let back = TrainConfig::from_yaml(&c.to_yaml(), "t").unwrap();
        assert!(back.model.light_one_hot);
    }

    #[test]
    fn leader_clamp_and_lane_snap_are_off_by_default_and_leave_old_hashes_alone() {
        let mut c = TrainConfig::default();
        assert!(!c.model.leader_clamp && !c.model.lane_snap);
        let yaml = c.to_yaml();
        assert!(!yaml.contains("leader_clamp") && !yaml.contains("lane_snap"));
        let before = c.hash_hex();
        c.model.leader_clamp = true;
        let clamp = c.hash_hex();
        assert_ne!(clamp, before);
        c.model.lane_snap = true;
        assert_ne!(c.hash_hex(), clamp);
        let back = TrainConfig::from_yaml(&c.to_yaml(), "t").unwrap();
        assert!(back.model.leader_clamp && back.model.lane_snap);
    }

    #[test]
    fn agent_light_is_off_by_default_and_leaves_old_hashes_alone() {
        let mut c = TrainConfig::default();
        assert!(!c.model.agent_light);
        assert!(!c.to_yaml().contains("agent_light"));
        let before = c.hash_hex();
        c.model.agent_light = true;
        assert_ne!(c.hash_hex(), before);
        let back = TrainConfig::from_yaml(&c.to_yaml(), "t").unwrap();
        assert!(back.model.agent_light);
    }

    #[test]
    fn defaults_are_paper_values() {
        let c = TrainConfig::default();
        assert_eq!(
            (c.model.d_model, c.model.layers, c.model.heads),
            (256, 3, 8)
        );
        assert_eq!(c.model.dropout, 0.1);
        assert_eq!((c.training.batch_size, c.training.lr), (64, 1e-4));
        assert_eq!(
            (c.training.plateau_patience, c.training.plateau_factor),
            (0, 0.3)
        );
        assert_eq!((c.ppo.gamma, c.ppo.gae_lambda, c.ppo.clip), (0.1, 0.9, 0.2));
        assert_eq!(
            (
                c.ppo.value_weight,
                c.ppo.policy_weight,
                c.ppo.entropy_weight
            ),
            (3.0, 100.0, 0.001)
        );
        assert_eq!(c.ppo.update_interval, 8);
        assert_eq!(c.num_modes(), 60);
        assert!(c.validate().is_ok());
    }

    #[test]
    fn unknown_key_is_named() {
        let e = TrainConfig::from_yaml("model:\n  d_modle: 64\n", "x.yaml").unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("x.yaml") && msg.contains("d_modle"), "{msg}");
    }

    #[test]
    fn bad_values_are_rejected() {
        let e = TrainConfig::from_yaml("model:\n  d_model: 60\n  heads: 8\n", "c").unwrap_err();
        assert!(e.to_string().contains("model.d_model"), "{e}");
        let e = TrainConfig::from_yaml("training:\n  stage: rlx\n", "c").unwrap_err();
        assert!(e.to_string().contains("rlx"), "{e}");
        let e = TrainConfig::from_yaml("ablation:\n  horizon: 9\n", "c").unwrap_err();
        assert!(e.to_string().contains("ablation.horizon"), "{e}");
        let e = TrainConfig::from_yaml("training:\n  grad_clip_norm: -1.0\n", "c").unwrap_err();
        assert!(e.to_string().contains("training.grad_clip_norm"), "{e}");
        assert!(TrainConfig::from_yaml("training:\n  grad_clip_norm: 1.0\n", "c").is_ok());
        let e = TrainConfig::from_yaml("training:\n  lanes: 3\n", "c").unwrap_err();
        assert!(e.to_string().contains("training.lanes"), "{e}");
        assert!(TrainConfig::from_yaml("training:\n  lanes: 1\n", "c").is_ok());
        let e = TrainConfig::from_yaml("training:\n  transition_overlap_weight: -1.0\n", "c")
            .unwrap_err();
        assert!(
            e.to_string().contains("training.transition_overlap_weight"),
            "{e}"
        );
        let e = TrainConfig::from_yaml("ablation:\n  plan_max_accel: -2.0\n", "c").unwrap_err();
        assert!(e.to_string().contains("ablation.plan_max_accel"), "{e}");
        // A run folder's config.yaml written before the key existed still loads (default 2.0).
        let old = TrainConfig::from_yaml("ablation:\n  rule_ttc: true\n", "c").unwrap();
        assert_eq!(old.ablation.plan_max_accel, 2.0);
    }

    #[test]
    fn an_unset_overlap_weight_is_not_written_and_keeps_the_hash() {
        let mut c = TrainConfig::default();
        assert!(!c.to_yaml().contains("transition_overlap_weight"));
        let before = c.hash_hex();
        c.training.transition_overlap_weight = 10.0;
        assert!(c.to_yaml().contains("transition_overlap_weight: 10.0"));
        assert_ne!(c.hash_hex(), before);
        let back = TrainConfig::from_yaml(&c.to_yaml(), "c").unwrap();
        assert_eq!(back.training.transition_overlap_weight, 10.0);
    }

    #[test]
    fn mirror_prob_is_checked_written_only_when_set_and_transition_only() {
        let c = TrainConfig::default();
        assert!(!c.to_yaml().contains("mirror_prob"));
        let e = TrainConfig::from_yaml("training:\n  stage: transition\n  mirror_prob: 1.5\n", "c")
            .unwrap_err();
        assert!(e.to_string().contains("training.mirror_prob"), "{e}");
        let e = TrainConfig::from_yaml("training:\n  stage: il\n  mirror_prob: 0.5\n", "c")
            .unwrap_err();
        assert!(e.to_string().contains("transition stage only"), "{e}");
        let t = TrainConfig::from_yaml("training:\n  stage: transition\n  mirror_prob: 0.5\n", "c")
            .unwrap();
        assert!(t.to_yaml().contains("mirror_prob: 0.5"));
        let mut z = t.clone();
        z.training.mirror_prob = 0.0;
        assert_ne!(t.hash_hex(), z.hash_hex());
    }

    #[test]
    fn the_inference_only_plan_bound_leaves_the_run_hash_alone() {
        // Checkpoints store the hash; one written before `plan_max_accel` existed must still
        // resume, so the key is absent from the hashed (and written) form at its default ...
        let d = TrainConfig::default();
        assert!(
            !serde_json::to_string(&d)
                .unwrap()
                .contains("plan_max_accel")
        );
        assert!(!d.to_yaml().contains("plan_max_accel"));
        // ... and changing it changes neither the hash nor a training key.
        let mut c = d.clone();
        c.ablation.plan_max_accel = 0.0;
        assert_eq!(c.hash_hex(), d.hash_hex());
        assert!(c.to_yaml().contains("plan_max_accel: 0"));
        assert_eq!(TrainConfig::from_yaml(&c.to_yaml(), "c").unwrap(), c);
        // A training key still does.
        c.training.lr *= 2.0;
        assert_ne!(c.hash_hex(), d.hash_hex());
    }

    #[test]
    fn yaml_round_trip_and_shipped_files() {
        let mut c = TrainConfig::default();
        c.training.stage = Stage::Il;
        c.ablation.mode_type = ModeType::Lon;
        let back = TrainConfig::from_yaml(&c.to_yaml(), "rt").unwrap();
        assert_eq!(back, c);
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/train");
        let d = TrainConfig::from_file(&root.join("default.yaml")).unwrap();
        assert_eq!(d, TrainConfig::default());
        let s = TrainConfig::from_file(&root.join("small.yaml")).unwrap();
        assert_eq!(
            (s.model.d_model, s.model.layers, s.training.batch_size),
            (64, 1, 16)
        );
    }

    /// Each recipe stage loads the previous stage's checkpoint into a planner built from its own
    /// config, so the CPU recipe's configs must agree on the whole model section.
    #[test]
    fn cpu_recipe_configs_share_one_model() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/train");
        let tm = TrainConfig::from_file(&root.join("cpu-transition.yaml")).unwrap();
        assert_eq!(tm.training.stage, Stage::Transition);
        assert_eq!(tm.model.transition_encoder_layers(), 2);
        for f in [
            "cpu-il.yaml",
            "cpu-rl.yaml",
            "cpu-rl-vanilla.yaml",
            "cpu-rl-rules.yaml",
        ] {
            let c = TrainConfig::from_file(&root.join(f)).unwrap();
            assert_eq!(
                c.model, tm.model,
                "{f}: model section differs from cpu-transition.yaml"
            );
        }
    }
}

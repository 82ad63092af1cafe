//! carp-train: the CarPlanner planner on burn 0.22 (flex CPU, wgpu GPU behind the `gpu` feature):
//! transition model, mode selector, autoregressive generator with the invariant-view module,
//! rule-augmented selector, imitation and PPO training, checkpoints and metrics.

pub mod agent_light;
pub mod augment;
pub mod checkpoint;
pub mod config;
pub mod device;
pub mod diagnostics;
pub mod dist;
pub mod error;
pub mod il;
pub mod lane_snap;
pub mod leader_clamp;
pub mod metrics;
pub mod model;
pub mod plan;
pub mod ppo;
pub mod rewards;
pub mod rl;
pub mod rng;
pub mod rollout;
pub mod rule_selector;
pub mod run;
pub mod schedule;
pub mod tensors;
pub mod testkit;

pub use config::TrainConfig;
pub use error::{Result, TrainError};

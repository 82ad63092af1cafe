//! carp-sim: closed-loop evaluation. Simulation with an LQR tracker on a kinematic bicycle
//! model, log-replayed (CLS-NR) or IDM (CLS-R) agents, baseline planners and the nuPlan CLS
//! metrics (nuplan-format §3.2, §5), plus the 2-D geometry helpers shared with carp-train.
//! Plain f64 code, no tensors, so tools and tests use it without burn.

pub mod controller;
pub mod error;
pub mod geometry;
pub mod idm_agents;
pub mod idm_planner;
pub mod map_query;
pub mod metrics;
pub mod open_loop;
pub mod path;
pub mod planners;
pub mod report;
pub mod retime;
pub mod sim;
pub mod trajectory;
pub mod vehicle;

pub use error::EvalError;
pub use metrics::aggregate::{ClsSummary, MetricScores};
pub use sim::{
    PlannerInput, PlannerRate, ScenarioResult, ScenarioSpec, SimConfig, SimJob, simulate,
    simulate_many,
};
pub use trajectory::{Trajectory, TrajectoryPoint};
pub use vehicle::{VehicleParams, VehicleState};

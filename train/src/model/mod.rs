//! The CarPlanner networks: PointNet encoders, the scene backbone, the non-reactive transition
//! model, the mode selector, the autoregressive generator and its invariant-view module.

pub mod encoder;
pub mod generator;
pub mod init;
pub mod ivm;
pub mod layers;
pub mod pointnet;
pub mod selector;
pub mod transition;

use burn::module::Module;
use burn::nn::{Linear, LinearConfig, Relu};
use burn::tensor::{Device, Tensor};

use crate::config::TrainConfig;
pub use encoder::{Backbone, Encoders, SceneTokens};
pub use generator::Generator;
pub use selector::ModeSelector;
pub use transition::TransitionModel;

/// Two-layer perceptron with ReLU, the heads of every module.
#[derive(Module, Debug)]
pub struct Mlp {
    l1: Linear,
    l2: Linear,
    act: Relu,
}

impl Mlp {
    /// in -> hidden -> out.
    pub fn new(input: usize, hidden: usize, out: usize, dev: &Device) -> Self {
        Self {
            l1: LinearConfig::new(input, hidden).init(dev),
            l2: LinearConfig::new(hidden, out).init(dev),
            act: Relu::new(),
        }
    }

    /// Applies the MLP on the last dim (on the rows flattened to 2-D, so each layer is one
    /// matmul rather than a batched one per leading index).
    pub fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        let mut dims = x.dims();
        let f = dims[D - 1];
        let rows = dims.iter().product::<usize>() / f.max(1);
        let y: Tensor<2> = self
            .l2
            .forward(self.act.forward(self.l1.forward(x.reshape([rows, f]))));
        dims[D - 1] = y.dims()[1];
        y.reshape(dims)
    }
}

/// The whole planner of Algorithm 1.
#[derive(Module, Debug)]
pub struct Planner {
    /// Non-reactive transition model beta (stage 1, then frozen).
    pub transition: TransitionModel,
    /// Mode selector.
    pub selector: ModeSelector,
    /// Trajectory generator (policy + value).
    pub generator: Generator,
}

impl Planner {
    /// Initialises every part from the config, weights drawn deterministically from
    /// `cfg.training.seed`.
    pub fn new(cfg: &TrainConfig, dev: &Device) -> Self {
        let p = Self {
            transition: TransitionModel::new(cfg, dev),
            selector: ModeSelector::new(cfg, dev),
            generator: Generator::new(cfg, dev),
        };
        let mut p = init::seeded(p, cfg.training.seed);
        p.transition = p.transition.with_zero_residual();
        p
    }

    /// The backbone (PointNets + fusion) the generator encodes its views with: its own, or the
    /// selector's with backbone sharing.
    pub fn generator_backbone(&self, sharing: bool) -> &Backbone {
        if sharing {
            &self.selector.backbone
        } else {
            &self.generator.backbone
        }
    }
}

//! Deterministic weight initialisation from the run seed with our own RNG, so a fixed seed gives
//! the same model whatever else uses burn's (process-global) device RNG.

use burn::module::{Module, ModuleMapper, Param};
use burn::tensor::{Tensor, TensorData};

use crate::rng::Rng;

struct SeededInit {
    rng: Rng,
}

impl ModuleMapper for SeededInit {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let rng = &mut self.rng;
        param.map(|t| {
            let dims = t.dims();
            let host: Vec<f32> = t.clone().try_into_vec_as::<f32>().unwrap_or_default();
            let constant = host.windows(2).all(|w| w[0] == w[1]);
            if D == 1 && constant {
                // LayerNorm gamma (ones) / beta (zeros): keep.
                return t;
            }
            // Uniform(-k, k), k = 1/sqrt(fan_in) (burn Linear weights are [in, out]).
            let fan_in = dims[0];
            let k = 1.0 / (fan_in.max(1) as f32).sqrt();
            let v: Vec<f32> = host.iter().map(|_| rng.range(-k, k)).collect();
            let dev = t.device();
            let fresh = Tensor::<D>::from_data(TensorData::new(v, dims), &dev);
            if t.is_require_grad() {
                fresh.require_grad()
            } else {
                fresh
            }
        })
    }
}

/// Re-draws every weight of `module` from `seed` (LayerNorm parameters kept).
pub fn seeded<M: Module>(module: M, seed: u64) -> M {
    module.map(&mut SeededInit {
        rng: Rng::new(seed ^ 0x5eed),
    })
}

//! PointNet: a per-point MLP followed by a max-pool over the valid points of each element.

use burn::module::Module;
use burn::nn::{LayerNorm, LayerNormConfig, Linear, LinearConfig, Relu};
use burn::tensor::{Device, Tensor};

/// Per-point Linear -> LayerNorm -> ReLU -> Linear, then masked max over points.
#[derive(Module, Debug)]
pub struct PointNet {
    l1: Linear,
    norm: LayerNorm,
    l2: Linear,
    act: Relu,
}

impl PointNet {
    /// Encoder of `input`-channel points into `d` features.
    pub fn new(input: usize, d: usize, dev: &Device) -> Self {
        Self {
            l1: LinearConfig::new(input, d).init(dev),
            norm: LayerNormConfig::new(d).init(dev),
            l2: LinearConfig::new(d, d).init(dev),
            act: Relu::new(),
        }
    }

    /// Parameter id of the first layer's weight (tests compare its gradients).
    pub fn l1_weight_id(&self) -> burn::module::ParamId {
        self.l1.weight.id
    }

    /// `x` [B, E, P, F], `valid` [B, E, P] (1 = valid) -> features [B, E, D] (zero for elements
    /// without any valid point) and element validity [B, E].
    pub fn forward(&self, x: Tensor<4>, valid: Tensor<3>) -> (Tensor<3>, Tensor<2>) {
        let [b, e, p, f] = x.dims();
        // The per-point MLP on the points flattened to rows: one [B E P, F] x [F, D] matmul per
        // layer instead of B E small batched ones (burn keeps a 4-D linear batched when the
        // rows per batch are few, repacking the weight for every batch).
        let h: Tensor<2> = self.l2.forward(
            self.act.forward(
                self.norm
                    .forward(self.l1.forward(x.reshape([b * e * p, f]))),
            ),
        );
        let d = h.dims()[1];
        let h: Tensor<4> = h.reshape([b, e, p, d]);
        let pen = (valid.clone() - 1.0).mul_scalar(1e9).unsqueeze_dim::<4>(3);
        let pooled: Tensor<3> = (h + pen).max_dim(2).reshape([b, e, d]);
        let elem: Tensor<2> = valid.max_dim(2).reshape([b, e]);
        (pooled * elem.clone().unsqueeze_dim(2), elem)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tensors::{tn, to_vec};

    #[test]
    fn padded_points_do_not_change_the_feature() {
        let _g = crate::testkit::rng_lock();
        let dev = Device::flex();
        dev.seed(1);
        let pn = PointNet::new(2, 4, &dev);
        // Element 0: two valid points; element 1: same points plus a wild padded one.
        let x = tn(
            &[
                1.0, 2.0, -1.0, 0.5, 0.0, 0.0, 1.0, 2.0, -1.0, 0.5, 99.0, -99.0,
            ],
            [1, 2, 3, 2],
            &dev,
        );
        let v = tn(&[1.0, 1.0, 0.0, 1.0, 1.0, 0.0], [1, 2, 3], &dev);
        let (f, e) = pn.forward(x, v);
        let f = to_vec(f);
        for i in 0..4 {
            assert!((f[i] - f[4 + i]).abs() < 1e-6, "{f:?}");
        }
        assert_eq!(to_vec(e), vec![1.0, 1.0]);
        // A fully padded element gives zeros and validity 0.
        let (f0, e0) = pn.forward(
            tn(&[3.0; 4], [1, 1, 2, 2], &dev),
            tn(&[0.0, 0.0], [1, 1, 2], &dev),
        );
        assert_eq!(to_vec(f0), vec![0.0; 4]);
        assert_eq!(to_vec(e0), vec![0.0]);
    }
}

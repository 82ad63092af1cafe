//! Diagonal Gaussian log-probability and entropy (burn has sampling only), differentiable.

use burn::tensor::Tensor;

/// ln(2 pi) / 2.
pub const HALF_LN_2PI: f32 = 0.918_938_5;

/// Log-density of `x` under N(mean, exp(log_std)^2), summed over the last dim: [X, A] -> [X].
pub fn log_prob(x: Tensor<2>, mean: Tensor<2>, log_std: Tensor<2>) -> Tensor<1> {
    let z = (x - mean) / log_std.clone().exp();
    let per = z.powi_scalar(2).mul_scalar(-0.5) - log_std - HALF_LN_2PI;
    per.sum_dim(1).squeeze_dim(1)
}

/// Entropy of the diagonal Gaussian, summed over the last dim: [X, A] -> [X].
pub fn entropy(log_std: Tensor<2>) -> Tensor<1> {
    (log_std + (0.5 + HALF_LN_2PI)).sum_dim(1).squeeze_dim(1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tensors::{t2, to_vec1};
    use burn::tensor::Device;

    #[test]
    fn log_prob_matches_hand_values() {
        let d = Device::flex();
        // One 2-D action: x = (1, 0), mean = (0, 0), std = (1, 2) (log_std = 0, ln 2).
        // dim 0: -0.5*1 - 0 - 0.9189385 = -1.4189385
        // dim 1: -0.5*0 - 0.6931472 - 0.9189385 = -1.6120857; sum = -3.0310242.
        // Second row: x = mean -> -0 - 2*0.9189385 = -1.837877 (std 1 both).
        let x = t2(&[1.0, 0.0, 3.0, -2.0], [2, 2], &d);
        let m = t2(&[0.0, 0.0, 3.0, -2.0], [2, 2], &d);
        let ls = t2(&[0.0, std::f32::consts::LN_2, 0.0, 0.0], [2, 2], &d);
        let lp = to_vec1(log_prob(x, m, ls));
        assert!((lp[0] - -3.031_024_2).abs() < 1e-5, "{lp:?}");
        assert!((lp[1] - -1.837_877).abs() < 1e-5, "{lp:?}");
    }

    #[test]
    fn entropy_matches_hand_values() {
        let d = Device::flex();
        // H = sum(0.5 + 0.5 ln 2pi + ln sigma): sigma = (1, e) -> 2*1.4189385 + 1 = 3.837877.
        let ls = t2(&[0.0, 1.0], [1, 2], &d);
        let h = to_vec1(entropy(ls));
        assert!((h[0] - 3.837_877).abs() < 1e-5, "{h:?}");
    }
}

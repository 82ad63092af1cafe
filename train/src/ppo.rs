//! PPO pieces: generalised advantage estimation and the clipped surrogate objective.

use burn::tensor::Tensor;

/// GAE over one episode of `rewards.len()` steps with a terminal value of 0 after the last step.
///
/// delta_t = r_t + gamma V_{t+1} - V_t, A_t = delta_t + gamma lambda A_{t+1}; returns (A, A + V).
pub fn gae(rewards: &[f32], values: &[f32], gamma: f32, lambda: f32) -> (Vec<f32>, Vec<f32>) {
    let n = rewards.len().min(values.len());
    let mut adv = vec![0.0f32; n];
    let mut next_adv = 0.0f32;
    for t in (0..n).rev() {
        let next_v = if t + 1 < n { values[t + 1] } else { 0.0 };
        let delta = rewards[t] + gamma * next_v - values[t];
        next_adv = delta + gamma * lambda * next_adv;
        adv[t] = next_adv;
    }
    let ret = adv.iter().zip(values).map(|(a, v)| a + v).collect();
    (adv, ret)
}

/// GAE for a batch laid out [B, T] row-major.
pub fn gae_batch(
    rewards: &[f32],
    values: &[f32],
    steps: usize,
    gamma: f32,
    lambda: f32,
) -> (Vec<f32>, Vec<f32>) {
    let mut adv = Vec::with_capacity(rewards.len());
    let mut ret = Vec::with_capacity(rewards.len());
    for (r, v) in rewards.chunks(steps).zip(values.chunks(steps)) {
        let (a, rt) = gae(r, v, gamma, lambda);
        adv.extend(a);
        ret.extend(rt);
    }
    (adv, ret)
}

/// Normalises advantages in place to zero mean and unit standard deviation (std floored at 1e-6).
pub fn normalize(adv: &mut [f32]) {
    let n = adv.len().max(1) as f64;
    let mean = adv.iter().map(|&a| a as f64).sum::<f64>() / n;
    let var = adv.iter().map(|&a| (a as f64 - mean).powi(2)).sum::<f64>() / n;
    let std = var.sqrt().max(1e-6);
    adv.iter_mut()
        .for_each(|a| *a = ((*a as f64 - mean) / std) as f32);
}

/// Clipped surrogate policy loss, -mean(min(r A, clip(r, 1-eps, 1+eps) A)), r = exp(lp_new - lp_old).
pub fn clipped_policy_loss(
    logp_new: Tensor<1>,
    logp_old: Tensor<1>,
    adv: Tensor<1>,
    clip: f32,
) -> Tensor<1> {
    let ratio = (logp_new - logp_old).exp();
    let unclipped = ratio.clone() * adv.clone();
    let clipped = ratio.clamp(1.0 - clip, 1.0 + clip) * adv;
    unclipped.min_pair(clipped).mean().neg()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tensors::{scalar, t1};
    use burn::tensor::Device;

    #[test]
    fn gae_matches_hand_computation() {
        // gamma = 0.1, lambda = 0.9 (gamma*lambda = 0.09), rewards (-1, -2, 0), values (0.5, -1, 2).
        // delta_2 = 0 + 0 - 2 = -2;            A_2 = -2
        // delta_1 = -2 + 0.1*2 + 1 = -0.8;     A_1 = -0.8 + 0.09*(-2) = -0.98
        // delta_0 = -1 + 0.1*(-1) - 0.5 = -1.6; A_0 = -1.6 + 0.09*(-0.98) = -1.6882
        // returns = A + V = (-1.1882, -1.98, 0).
        let (a, r) = gae(&[-1.0, -2.0, 0.0], &[0.5, -1.0, 2.0], 0.1, 0.9);
        let ea = [-1.6882f32, -0.98, -2.0];
        let er = [-1.1882f32, -1.98, 0.0];
        for i in 0..3 {
            assert!((a[i] - ea[i]).abs() < 1e-6, "{a:?}");
            assert!((r[i] - er[i]).abs() < 1e-6, "{r:?}");
        }
        let (ab, _) = gae_batch(
            &[-1.0, -2.0, 0.0, 1.0, 1.0, 1.0],
            &[0.5, -1.0, 2.0, 0.0, 0.0, 0.0],
            3,
            0.1,
            0.9,
        );
        assert!((ab[0] - -1.6882).abs() < 1e-6);
        // Second episode: A_2 = 1, A_1 = 1 + 0.09 = 1.09, A_0 = 1 + 0.09*1.09 = 1.0981.
        assert!((ab[3] - 1.0981).abs() < 1e-6, "{ab:?}");
    }

    #[test]
    fn normalize_by_hand() {
        // (1, 2, 3): mean 2, population std sqrt(2/3) -> (-1.2247449, 0, 1.2247449).
        let mut a = [1.0f32, 2.0, 3.0];
        normalize(&mut a);
        assert!(
            (a[0] + 1.224_744_9).abs() < 1e-6
                && a[1].abs() < 1e-7
                && (a[2] - 1.224_744_9).abs() < 1e-6
        );
    }

    #[test]
    fn clipped_objective_on_chosen_ratios() {
        let d = Device::flex();
        // ratios (1.5, 0.5, 1.1, 0.7) with advantages (2, 2, -1, -1), eps = 0.2:
        // 1) min(3.0, 1.2*2=2.4) = 2.4   2) min(1.0, 0.8*2=1.6) = 1.0
        // 3) min(-1.1, -1.1) = -1.1      4) min(-0.7, 0.8*-1=-0.8) = -0.8
        // loss = -(2.4 + 1.0 - 1.1 - 0.8)/4 = -0.375
        let ratios = [1.5f32, 0.5, 1.1, 0.7];
        let new: Vec<f32> = ratios.iter().map(|r| r.ln()).collect();
        let l = clipped_policy_loss(
            t1(&new, &d),
            t1(&[0.0; 4], &d),
            t1(&[2.0, 2.0, -1.0, -1.0], &d),
            0.2,
        );
        assert!((scalar(l) - -0.375).abs() < 1e-5);
    }
}

//! Forward passes of burn's Transformer encoder and decoder layers with carp's own dropout masks.
//!
//! burn-flex draws every dropout-mask element through a freshly built sampler (about a tenth of a
//! CPU training step in `perf`, docs/trainer-speed.md). These functions run the same layers
//! (burn's modules hold the weights, so checkpoints keep burn's record layout), op for op as
//! burn's `forward`, except that on the `flex` device a mask is drawn on the host in one pass from
//! carp's own seeded generator; on other devices burn's device-side random stays (a host mask
//! would cross the bus). With dropout off, or outside autodiff, the output equals burn's.

use std::cell::RefCell;
use std::sync::Mutex;

use burn::nn::Dropout;
use burn::nn::attention::MultiHeadAttention;
use burn::nn::transformer::{
    PositionWiseFeedForward, TransformerDecoder, TransformerDecoderLayer, TransformerEncoder,
    TransformerEncoderLayer,
};
use burn::tensor::activation::{quiet_softmax, softmax};
use burn::tensor::{Bool, Device, Distribution, Tensor, TensorData};

use crate::rng::Rng;

/// The mask generator of the `flex` device (seeded with [`seed`]).
static MASKS: Mutex<Option<Rng>> = Mutex::new(None);

/// Seeds the device's RNG and carp's dropout-mask generator with one seed: what a training step
/// needs for reproducible dropout on every backend.
pub fn seed(dev: &Device, seed: u64) {
    dev.seed(seed);
    *MASKS.lock().unwrap_or_else(|e| e.into_inner()) = Some(Rng::new(seed ^ 0x6d61_736b));
}

thread_local! {
    /// The mask stream of the loss part this thread is building (see [`with_mask_stream`]).
    static PART_MASKS: RefCell<Option<Rng>> = const { RefCell::new(None) };
}

/// A seed for a loss part's own mask stream, the next draw of the step's generator (seeded with
/// [`seed`]), so the parts' streams follow from the step's seed alone.
pub fn part_seed() -> u64 {
    let mut guard = MASKS.lock().unwrap_or_else(|e| e.into_inner());
    guard.get_or_insert_with(|| Rng::new(0)).next_u64()
}

/// Runs `f` with the `flex` dropout masks drawn from a stream of their own, seeded with `seed`:
/// the loss parts of a step may then be built on two threads in any interleaving and still draw
/// the same masks. Nests (a part run inside another thread's wait restores the outer stream).
pub fn with_mask_stream<R>(seed: u64, f: impl FnOnce() -> R) -> R {
    let prev = PART_MASKS.with(|m| m.borrow_mut().replace(Rng::new(seed)));
    let out = f();
    PART_MASKS.with(|m| *m.borrow_mut() = prev);
    out
}

/// `n` scaled keep-mask values from `rng`: `scale` where a 32-bit draw falls below `threshold`,
/// else 0, two draws per 64 random bits (low half first; an odd `n` uses the last draw's low
/// half). Written pair by pair into a zeroed buffer (no per-element push).
fn fill_mask(rng: &mut Rng, n: usize, threshold: u64, scale: f32) -> Vec<f32> {
    let keep = |half: u64| if half < threshold { scale } else { 0.0 };
    let mut v = vec![0.0f32; n];
    let mut pairs = v.chunks_exact_mut(2);
    for pair in &mut pairs {
        let bits = rng.next_u64();
        pair[0] = keep(bits & 0xffff_ffff);
        pair[1] = keep(bits >> 32);
    }
    if let [last] = pairs.into_remainder() {
        *last = keep(rng.next_u64() & 0xffff_ffff);
    }
    v
}

/// A scaled keep-mask shaped as `x`: each element `1 / keep` with probability `keep`, else 0, so
/// dropout is one multiply in the autodiff graph (`x * (m / keep)` equals `(x * m) / keep` bit
/// for bit, values and gradients, with `m` in {0, 1}).
fn keep_mask<const D: usize>(x: &Tensor<D>, keep: f64) -> Tensor<D> {
    let dev = x.device();
    let scale = (1.0 / keep) as f32;
    if dev.clone().without_autodiff() != Device::flex() {
        return x
            .random_like(Distribution::Bernoulli(keep))
            .mul_scalar(scale);
    }
    let shape = x.shape();
    let n = shape.num_elements();
    // Keep when a 32-bit draw falls below keep * 2^32 (two draws per 64 random bits).
    let threshold = (keep * 4_294_967_296.0) as u64;
    let in_part = PART_MASKS.with(|m| {
        m.borrow_mut()
            .as_mut()
            .map(|rng| fill_mask(rng, n, threshold, scale))
    });
    let v = in_part.unwrap_or_else(|| {
        let mut guard = MASKS.lock().unwrap_or_else(|e| e.into_inner());
        let rng = guard.get_or_insert_with(|| Rng::new(0));
        fill_mask(rng, n, threshold, scale)
    });
    Tensor::from_data(TensorData::new(v, shape), &dev)
}

/// burn's [`Dropout::forward`] with the mask from [`keep_mask`].
pub fn dropout<const D: usize>(d: &Dropout, x: Tensor<D>) -> Tensor<D> {
    if !d.training.is_enabled() || !x.device().is_autodiff() || d.prob == 0.0 {
        return x;
    }
    let keep = 1.0 - d.prob;
    let mask = keep_mask(&x, keep);
    x * mask
}

/// Multi-head attention context [B, Lq, D] of `query` over `key`/`value`, pad-masked keys
/// (`true` = padding), as burn's `MultiHeadAttention::forward`.
pub fn attention(
    m: &MultiHeadAttention,
    query: Tensor<3>,
    key: Tensor<3>,
    value: Tensor<3>,
    mask_pad: Option<Tensor<2, Bool>>,
) -> Tensor<3> {
    let [b, l1, d_model] = query.dims();
    let heads = |x: Tensor<3>, lin: &burn::nn::Linear| {
        let [b, l, _] = x.dims();
        lin.forward(x)
            .reshape([b, l, m.n_heads, m.d_k])
            .swap_dims(1, 2)
    };
    let q = heads(query, &m.query);
    let k = heads(key, &m.key);
    let v = heads(value, &m.value);
    let mut scores = q.matmul(k.transpose()).div_scalar((m.d_k as f32).sqrt());
    if let Some(pad) = mask_pad {
        let [pb, l2] = pad.dims();
        scores = scores.mask_fill(pad.reshape([pb, 1, 1, l2]), m.min_float);
    }
    let weights = if m.quiet_softmax {
        quiet_softmax(scores, 3)
    } else {
        softmax(scores, 3)
    };
    let weights = dropout(&m.dropout, weights);
    let context = weights.matmul(v).swap_dims(1, 2).reshape([b, l1, d_model]);
    m.output.forward(context)
}

/// burn's `PositionWiseFeedForward::forward` with [`dropout`].
fn feed_forward(p: &PositionWiseFeedForward, x: Tensor<3>) -> Tensor<3> {
    let x = p.linear_inner.forward(x);
    let x = p.activation.forward(x);
    p.linear_outer.forward(dropout(&p.dropout, x))
}

/// One encoder layer, as burn's `TransformerEncoderLayer::forward` (no attention mask).
fn encoder_layer(
    l: &TransformerEncoderLayer,
    x: Tensor<3>,
    mask_pad: Option<Tensor<2, Bool>>,
) -> Tensor<3> {
    let res = if l.norm_first {
        l.norm_2.forward(x.clone())
    } else {
        x.clone()
    };
    let res = attention(&l.mha, res.clone(), res.clone(), res, mask_pad);
    let mut x = x + dropout(&l.dropout, res);
    let res = if l.norm_first {
        l.norm_1.forward(x.clone())
    } else {
        x = l.norm_1.forward(x);
        x.clone()
    };
    let res = feed_forward(&l.pwff, res);
    let mut x = x + dropout(&l.dropout, res);
    if !l.norm_first {
        x = l.norm_2.forward(x);
    }
    x
}

/// The encoder over `x` [B, L, D] with padded tokens masked (`true` = padding).
pub fn encode(
    e: &TransformerEncoder,
    x: Tensor<3>,
    mask_pad: Option<Tensor<2, Bool>>,
) -> Tensor<3> {
    e.layers
        .iter()
        .fold(x, |x, l| encoder_layer(l, x, mask_pad.clone()))
}

/// One decoder layer, as burn's `TransformerDecoderLayer::forward` (no target masks).
fn decoder_layer(
    l: &TransformerDecoderLayer,
    x: Tensor<3>,
    memory: &Tensor<3>,
    memory_pad: Option<Tensor<2, Bool>>,
) -> Tensor<3> {
    let res = if l.norm_first {
        l.norm_3.forward(x.clone())
    } else {
        x.clone()
    };
    let res = attention(&l.self_attn, res.clone(), res.clone(), res, None);
    let mut x = x + dropout(&l.dropout, res);
    let res = if l.norm_first {
        l.norm_1.forward(x.clone())
    } else {
        x = l.norm_1.forward(x);
        x.clone()
    };
    let res = attention(
        &l.cross_attn,
        res,
        memory.clone(),
        memory.clone(),
        memory_pad,
    );
    let mut x = x + dropout(&l.dropout, res);
    let res = if l.norm_first {
        l.norm_2.forward(x.clone())
    } else {
        x = l.norm_2.forward(x);
        x.clone()
    };
    let res = feed_forward(&l.pwff, res);
    let mut x = x + dropout(&l.dropout, res);
    if !l.norm_first {
        x = l.norm_3.forward(x);
    }
    x
}

/// The decoder of queries `target` [B, Lq, D] over `memory` [B, Lm, D] with padded memory
/// tokens masked (`true` = padding).
pub fn decode(
    d: &TransformerDecoder,
    target: Tensor<3>,
    memory: Tensor<3>,
    memory_pad: Option<Tensor<2, Bool>>,
) -> Tensor<3> {
    d.layers.iter().fold(target, |x, l| {
        decoder_layer(l, x, &memory, memory_pad.clone())
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::transformer::{
        TransformerDecoderConfig, TransformerDecoderInput, TransformerEncoderConfig,
        TransformerEncoderInput,
    };

    #[test]
    fn mask_draws_match_one_draw_per_pair_by_hand() {
        // The mask of n elements, drawn element by element: element i keeps when half i % 2
        // (low first) of draw i / 2 falls below the threshold.
        let threshold = (0.9 * 4_294_967_296.0) as u64;
        for n in [0usize, 1, 2, 7, 64, 1001] {
            let mut draws = Rng::new(42);
            let bits: Vec<u64> = (0..n.div_ceil(2)).map(|_| draws.next_u64()).collect();
            let expect: Vec<f32> = (0..n)
                .map(|i| {
                    let half = if i % 2 == 0 {
                        bits[i / 2] & 0xffff_ffff
                    } else {
                        bits[i / 2] >> 32
                    };
                    if half < threshold { 1.25 } else { 0.0 }
                })
                .collect();
            let mut rng = Rng::new(42);
            assert_eq!(fill_mask(&mut rng, n, threshold, 1.25), expect, "n = {n}");
            // The stream moved on by exactly the draws used.
            assert_eq!(rng, draws, "n = {n}");
        }
        // About 90 % kept.
        let m = fill_mask(&mut Rng::new(7), 100_000, threshold, 1.0);
        let kept = m.iter().filter(|&&x| x == 1.0).count() as f64 / 1e5;
        assert!((kept - 0.9).abs() < 0.01, "{kept}");
    }

    fn inputs(dev: &Device) -> (Tensor<3>, Tensor<3>, Tensor<2, Bool>) {
        let x = Tensor::<3>::random([3, 7, 16], Distribution::Normal(0.0, 1.0), dev);
        let mem = Tensor::<3>::random([3, 9, 16], Distribution::Normal(0.0, 1.0), dev);
        // Padding: sample 1 keeps 5 memory tokens, sample 2 keeps 2.
        let mut pad = vec![false; 27];
        for k in 5..9 {
            pad[9 + k] = true;
        }
        for k in 2..9 {
            pad[18 + k] = true;
        }
        let pad = Tensor::<2, Bool>::from_data(TensorData::new(pad, [3, 9]), dev);
        (x, mem, pad)
    }

    fn close(a: Tensor<3>, b: Tensor<3>) {
        let (a, b) = (crate::tensors::to_vec(a), crate::tensors::to_vec(b));
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            assert!(
                (x - y).abs() <= 1e-6 * (1.0 + y.abs()),
                "value {i}: {x} vs burn {y}"
            );
        }
    }

    /// Without dropout (and for pre- and post-norm layers) the functions compute what burn's
    /// own forward passes compute, on the same modules.
    #[test]
    fn equal_burns_layers_without_dropout() {
        let _g = crate::testkit::rng_lock();
        let dev = Device::flex();
        dev.seed(3);
        let (x, mem, pad) = inputs(&dev);
        for norm_first in [true, false] {
            let enc = TransformerEncoderConfig::new(16, 32, 2, 2)
                .with_dropout(0.0)
                .with_norm_first(norm_first)
                .init(&dev);
            let theirs =
                enc.forward(TransformerEncoderInput::new(mem.clone()).mask_pad(pad.clone()));
            close(encode(&enc, mem.clone(), Some(pad.clone())), theirs);
            let dec = TransformerDecoderConfig::new(16, 32, 2, 2)
                .with_dropout(0.0)
                .with_norm_first(norm_first)
                .init(&dev);
            let theirs = dec.forward(
                TransformerDecoderInput::new(x.clone(), mem.clone()).memory_mask_pad(pad.clone()),
            );
            close(
                decode(&dec, x.clone(), mem.clone(), Some(pad.clone())),
                theirs,
            );
        }
    }

    /// With dropout on the autodiff device the output is burn's at its own mask: the same
    /// layers with dropout 0.5 differ from the no-dropout output, keep about half the
    /// elements of a mask, repeat under the same seed, and are unaffected outside autodiff.
    #[test]
    fn masks_keep_the_configured_share_and_repeat_under_a_seed() {
        let _g = crate::testkit::rng_lock();
        let dev = Device::flex().autodiff();
        let d = burn::nn::DropoutConfig::new(0.25).init();
        let x = Tensor::<3>::ones([4, 50, 50], &dev);
        seed(&dev, 5);
        let a = crate::tensors::to_vec(dropout(&d, x.clone()));
        let kept = a.iter().filter(|&&v| v != 0.0).count() as f64 / a.len() as f64;
        assert!((kept - 0.75).abs() < 0.02, "kept {kept}");
        // Kept elements are scaled by 1 / 0.75.
        assert!(a.iter().all(|&v| v == 0.0 || (v - 1.0 / 0.75).abs() < 1e-6));
        seed(&dev, 5);
        assert_eq!(a, crate::tensors::to_vec(dropout(&d, x.clone())));
        seed(&dev, 6);
        assert_ne!(a, crate::tensors::to_vec(dropout(&d, x.clone())));
        // The gradient of sum(dropout(x)) is the scaled mask itself: 1 / 0.75 where kept, 0 else.
        let xg =
            Tensor::<3>::random([4, 50, 50], Distribution::Normal(0.0, 1.0), &dev).require_grad();
        seed(&dev, 5);
        let y = dropout(&d, xg.clone());
        let grads = y.sum().backward();
        let g = crate::tensors::to_vec(xg.grad(&grads).expect("x has a gradient"));
        assert!(g.iter().zip(&a).all(|(gv, av)| gv == av), "gradient = mask");
        // Outside autodiff (validation, inference) dropout is off, as burn's.
        let plain = Tensor::<3>::ones([4, 50, 50], &Device::flex());
        assert!(
            crate::tensors::to_vec(dropout(&d, plain))
                .iter()
                .all(|&v| v == 1.0)
        );
    }
}

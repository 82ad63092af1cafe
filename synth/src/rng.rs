//! A small seeded random number generator (SplitMix64) and token minting.
//!
//! The workspace has no `rand`; the generator only needs reproducible uniform and normal
//! draws, so a 20-line SplitMix64 keeps every output a pure function of the seed.

/// The SplitMix64 finaliser: a bijection on u64 with good avalanche.
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Seeded SplitMix64 stream.
#[derive(Debug, Clone)]
pub struct Rng {
    state: u64,
}

impl Rng {
    /// A stream for `seed`, decorrelated from other streams by `stream`.
    pub fn new(seed: u64, stream: u64) -> Self {
        Rng {
            state: mix64(seed ^ mix64(stream.wrapping_add(0x9e37_79b9_7f4a_7c15))),
        }
    }

    /// Next raw 64-bit value.
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix64(self.state)
    }

    /// Uniform in [0, 1).
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.f64()
    }

    /// Uniform integer in [0, n); 0 when n == 0.
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next_u64() % n as u64) as usize
        }
    }

    /// True with probability p.
    pub fn chance(&mut self, p: f64) -> bool {
        self.f64() < p
    }

    /// Standard normal draw (Box-Muller).
    pub fn normal(&mut self) -> f64 {
        let u1 = self.f64().max(1e-300);
        let u2 = self.f64();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// Mints unique 8-byte tokens: a bijective mix of (salt, counter), so tokens never repeat
/// within one minter and look random like nuPlan's.
#[derive(Debug, Clone)]
pub struct TokenMint {
    salt: u64,
    counter: u64,
}

impl TokenMint {
    /// A minter for one log (salt derived from seed and log index).
    pub fn new(salt: u64) -> Self {
        TokenMint {
            salt: mix64(salt),
            counter: 0,
        }
    }

    /// The next token, 8 bytes big-endian.
    pub fn mint(&mut self) -> [u8; 8] {
        self.counter += 1;
        mix64(self.salt.wrapping_add(self.counter)).to_be_bytes()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mix64_reference_value() {
        // SplitMix64's first output for seed 0 is 0xe220a8397b1dcdaf (Vigna's reference code:
        // state += golden gamma, then this finaliser).
        assert_eq!(mix64(0x9e37_79b9_7f4a_7c15), 0xe220_a839_7b1d_cdaf);
    }

    #[test]
    fn tokens_unique_and_uniform_in_range() {
        let mut m = TokenMint::new(7);
        let mut seen: Vec<[u8; 8]> = (0..10_000).map(|_| m.mint()).collect();
        seen.sort();
        seen.dedup();
        assert_eq!(seen.len(), 10_000);
        let mut r = Rng::new(1, 2);
        let mean: f64 = (0..20_000).map(|_| r.f64()).sum::<f64>() / 20_000.0;
        assert!((mean - 0.5).abs() < 0.01, "{mean}");
    }
}

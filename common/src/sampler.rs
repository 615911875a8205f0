//! Deterministic random numbers: a pure function of (seed, pixel, sample index, dimension).
//!
//! There is no generator state to carry between samples. Each camera sample
//! owns a [`SampleStream`] keyed by (job seed, pixel index, sample index); the
//! n-th number drawn from it is a hash of that key and n. So a unit traced
//! twice, on any machine, in any batch split, draws the same numbers.

use glam::{DVec2, DVec3};

/// The random numbers of one camera sample.
#[derive(Debug, Clone)]
pub struct SampleStream {
    key: u64,
    dimension: u64,
}

impl SampleStream {
    pub fn new(seed: u64, pixel_index: u64, sample_index: u64) -> Self {
        // Each input goes through the mixer before the next is folded in, so
        // structured inputs (consecutive pixels and samples) give unrelated keys.
        let key = mix64(mix64(mix64(seed ^ 0x6c75_7841_7572_756d) ^ pixel_index) ^ sample_index);
        SampleStream { key, dimension: 0 }
    }

    /// Uniform in [0, 1), 53 bits.
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        let bits = mix64(self.key.wrapping_add(self.dimension.wrapping_mul(GOLDEN_GAMMA)));
        self.dimension += 1;
        (bits >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    #[inline]
    pub fn next_2d(&mut self) -> DVec2 {
        DVec2::new(self.next_f64(), self.next_f64())
    }

    #[inline]
    pub fn next_3d(&mut self) -> DVec3 {
        DVec3::new(self.next_f64(), self.next_f64(), self.next_f64())
    }
}

/// SplitMix64's increment: an odd constant near 2^64 / golden ratio.
const GOLDEN_GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

/// SplitMix64's finaliser (Stafford's variant 13): a bijective 64-bit mixer
/// that passes BigCrush when fed a Weyl sequence, which is how `next_f64` uses it.
#[inline]
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_key_same_numbers() {
        let mut a = SampleStream::new(7, 1234, 99);
        let mut b = SampleStream::new(7, 1234, 99);
        for _ in 0..100 {
            assert_eq!(a.next_f64().to_bits(), b.next_f64().to_bits());
        }
    }

    #[test]
    fn neighbouring_keys_differ() {
        let first = |seed, pixel, sample| SampleStream::new(seed, pixel, sample).next_f64();
        let base = first(1, 10, 10);
        assert_ne!(base, first(2, 10, 10));
        assert_ne!(base, first(1, 11, 10));
        assert_ne!(base, first(1, 10, 11));
        // Swapping pixel and sample must not collide either.
        assert_ne!(first(1, 3, 5), first(1, 5, 3));
    }

    /// Mean and variance of U[0,1) over 10^6 draws across many keys: the
    /// standard error of the mean is sqrt(1/12/1e6) = 2.9e-4, so 5 sigma is 1.5e-3.
    #[test]
    fn uniform_moments() {
        let n = 1_000_000u64;
        let (mut sum, mut sum_sq) = (0.0, 0.0);
        for i in 0..n {
            let mut s = SampleStream::new(42, i / 16, i % 16);
            let u = s.next_f64();
            assert!((0.0..1.0).contains(&u));
            sum += u;
            sum_sq += u * u;
        }
        let mean = sum / n as f64;
        let var = sum_sq / n as f64 - mean * mean;
        assert!((mean - 0.5).abs() < 1.5e-3, "mean {mean}");
        // Var of u^2 terms: sd of the variance estimate ~ sqrt(1/180/n) = 7.5e-5.
        assert!((var - 1.0 / 12.0).abs() < 4e-4, "variance {var}");
    }
}

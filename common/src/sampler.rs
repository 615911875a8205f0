//! Deterministic random numbers: a pure function of (seed, pixel, sample index, dimension).
//!
//! There is no generator state to carry between samples. Each camera sample
//! owns a [`SampleStream`] keyed by (job seed, pixel index, sample index); the
//! n-th draw from it depends on that key and n alone. So a unit traced twice,
//! on any machine, in any batch split, draws the same numbers.
//!
//! Two samplers share that contract ([`Sampler`]):
//!
//! - `independent`: every number is a hash of (key, n), independent of all others.
//! - `sobol`: the n-th draw of sample i is point i of a 1-, 2- or 3-dimensional
//!   Sobol sequence (the first three Sobol dimensions), with the sample index
//!   shuffled and the point Owen-scrambled by hashes of (seed, pixel, n).
//!   This is Burley's "Practical Hash-based Owen Scrambling" (JCGT 2020):
//!   the Laine–Karras style hash applies a nested uniform scramble, which
//!   keeps every elementary-interval stratification of the sequence, and
//!   each draw of a path gets its own shuffle of the sample index (padding),
//!   so draws of one path are decorrelated from each other. Within a pixel,
//!   any 2^k consecutive samples starting at a multiple of 2^k put one point
//!   of each 2D draw in every elementary interval of area 2^−k.

use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

/// Which numbers the camera samples draw: a closed set named in render settings.
///
/// Sobol is the default: `lux bench accuracy` measured 1.4–2.0× lower
/// transient-volume error than independent numbers at equal wall time with
/// NEE (1.0–1.3× with brute force) on the default scene (README, "Speed
/// versus accuracy"). A settings JSON without the field still means
/// independent, the sampler of every job made before the choice existed, so
/// stored jobs keep their meaning and their ids.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Sampler {
    /// Independent uniform numbers (a hash per draw).
    Independent,
    /// Owen-scrambled, index-shuffled Sobol points (stratified in every 1D and 2D draw).
    #[default]
    Sobol,
}

impl Sampler {
    /// The name used in settings and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Sampler::Independent => "independent",
            Sampler::Sobol => "sobol",
        }
    }

    /// What a settings JSON without a `sampler` field means.
    pub fn unspecified() -> Sampler {
        Sampler::Independent
    }

    /// Whether settings JSON leaves this sampler out (it is what a missing
    /// field means, so job ids from before the choice existed do not change).
    pub fn is_unspecified(&self) -> bool {
        *self == Sampler::unspecified()
    }
}

/// The random numbers of one camera sample.
#[derive(Debug, Clone)]
pub struct SampleStream {
    /// Independent: the key of this sample. Sobol: the key of this pixel
    /// (and of the 2^32-sample block the sample is in).
    key: u64,
    /// Draws made so far (a 2D or 3D draw counts as one for Sobol, as two or three for independent).
    dimension: u64,
    /// Sobol: the sample's index inside its 2^32-sample block, bit-reversed
    /// (the form the index shuffle takes; reversed once here, not per draw).
    sobol_index_reversed: Option<u32>,
}

impl SampleStream {
    /// The independent sampler's stream.
    pub fn new(seed: u64, pixel_index: u64, sample_index: u64) -> Self {
        // Each input goes through the mixer before the next is folded in, so
        // structured inputs (consecutive pixels and samples) give unrelated keys.
        let key = mix64(mix64(mix64(seed ^ 0x6c75_7841_7572_756d) ^ pixel_index) ^ sample_index);
        SampleStream { key, dimension: 0, sobol_index_reversed: None }
    }

    /// The stream of `sampler` for (seed, pixel, sample).
    pub fn with_sampler(sampler: Sampler, seed: u64, pixel_index: u64, sample_index: u64) -> Self {
        match sampler {
            Sampler::Independent => SampleStream::new(seed, pixel_index, sample_index),
            Sampler::Sobol => {
                // The Sobol index has 32 bits; each block of 2^32 samples gets
                // its own scramble (samples beyond 2^32 per pixel stay unbiased).
                let block = sample_index >> 32;
                let key = mix64(mix64(mix64(seed ^ 0x736f_626f_6c5f_6c75) ^ pixel_index) ^ block);
                SampleStream { key, dimension: 0, sobol_index_reversed: Some((sample_index as u32).reverse_bits()) }
            }
        }
    }

    /// The stream of sample `sample_index` of the pixel `pixel` holds: what
    /// [`SampleStream::with_sampler`] gives, with the pixel's part of the key hashed once.
    #[inline]
    pub fn of_pixel(pixel: &PixelStreams, sample_index: u64) -> Self {
        match pixel.sampler {
            Sampler::Independent => {
                SampleStream { key: mix64(pixel.pixel_key ^ sample_index), dimension: 0, sobol_index_reversed: None }
            }
            Sampler::Sobol => {
                let block = sample_index >> 32;
                let key = if block == 0 { pixel.sobol_block0_key } else { mix64(pixel.pixel_key ^ block) };
                SampleStream { key, dimension: 0, sobol_index_reversed: Some((sample_index as u32).reverse_bits()) }
            }
        }
    }

    /// Uniform in [0, 1): 53 random bits (independent), or a 32-bit Sobol
    /// coordinate centred in its 2^−32 interval (sobol).
    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn next_f64(&mut self) -> f64 {
        match self.sobol_index_reversed {
            None => self.next_independent(),
            Some(index) => {
                let [x, _, _] = self.next_sobol::<1>(index);
                x
            }
        }
    }

    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn next_2d(&mut self) -> DVec2 {
        match self.sobol_index_reversed {
            None => DVec2::new(self.next_independent(), self.next_independent()),
            Some(index) => {
                let [x, y, _] = self.next_sobol::<2>(index);
                DVec2::new(x, y)
            }
        }
    }

    #[inline(always)] // in the wider copies of the tracer's loop (crate::isa)
    pub fn next_3d(&mut self) -> DVec3 {
        match self.sobol_index_reversed {
            None => DVec3::new(self.next_independent(), self.next_independent(), self.next_independent()),
            Some(index) => {
                let [x, y, z] = self.next_sobol::<3>(index);
                DVec3::new(x, y, z)
            }
        }
    }

    #[inline]
    fn next_independent(&mut self) -> f64 {
        let bits = mix64(self.key.wrapping_add(self.dimension.wrapping_mul(GOLDEN_GAMMA)));
        self.dimension += 1;
        unit_f64(bits >> 11)
    }

    /// The first `N` (≤ 3) coordinates of the shuffled, scrambled Sobol point
    /// for this draw. Each coordinate is its 32-bit scrambled Sobol value
    /// plus half of 2^−32: the centre of the value's interval, so values lie
    /// in (0, 1) and every stratum of the sequence is kept.
    ///
    /// The scramble is applied as reverse(LK(reverse(x))), and the work is
    /// arranged so each reversal is paid once: the index arrives reversed,
    /// coordinate 0 of a point is its reversed index, the tables of
    /// coordinates 1 and 2 hold reversed direction numbers, and the first two
    /// coordinates are reversed back together, as one 64-bit word.
    #[inline]
    fn next_sobol<const N: usize>(&mut self, index_reversed: u32) -> [f64; 3] {
        let draw_key = mix64(self.key.wrapping_add(self.dimension.wrapping_mul(GOLDEN_GAMMA)));
        self.dimension += 1;
        // The shuffled index and its reversal (= coordinate 0 of the point).
        let shuffled_reversed = laine_karras_permutation(index_reversed, draw_key as u32);
        let shuffled = shuffled_reversed.reverse_bits();
        // Scramble seeds of the coordinates: two 32-bit halves of one hash, and a third if needed.
        let seeds = mix64(draw_key ^ 0x5eed_5eed_5eed_5eed);
        let third = if N > 2 { mix64(seeds) as u32 } else { 0 };
        let scramble_seeds = [seeds as u32, (seeds >> 32) as u32, third];
        // The coordinates reversed, so the scramble needs no reversal on the way in.
        let scrambled = |j: usize| {
            let reversed = if j == 0 { shuffled } else { sobol_reversed(shuffled, j) };
            laine_karras_permutation(reversed, scramble_seeds[j])
        };
        let unit = |bits: u32| (bits as f64 + 0.5) * (1.0 / 4_294_967_296.0);
        if N == 1 {
            return [unit(scrambled(0).reverse_bits()), 0.0, 0.0];
        }
        // One 64-bit reversal undoes two coordinates' (it swaps the halves too).
        let xy = (u64::from(scrambled(1)) << 32 | u64::from(scrambled(0))).reverse_bits();
        let (x, y) = (unit((xy >> 32) as u32), unit(xy as u32));
        let z = if N > 2 { unit(scrambled(2).reverse_bits()) } else { 0.0 };
        [x, y, z]
    }
}

/// The per-pixel part of a pixel's sample streams, for [`SampleStream::of_pixel`].
#[derive(Debug, Clone, Copy)]
pub struct PixelStreams {
    sampler: Sampler,
    /// The key after seed and pixel are folded in (the sampler's own constant included).
    pixel_key: u64,
    /// Sobol: the key of the first 2^32-sample block.
    sobol_block0_key: u64,
}

impl PixelStreams {
    pub fn new(sampler: Sampler, seed: u64, pixel_index: u64) -> PixelStreams {
        let salt = match sampler {
            Sampler::Independent => 0x6c75_7841_7572_756d,
            Sampler::Sobol => 0x736f_626f_6c5f_6c75,
        };
        let pixel_key = mix64(mix64(seed ^ salt) ^ pixel_index);
        PixelStreams { sampler, pixel_key, sobol_block0_key: mix64(pixel_key) }
    }
}

/// 53 random bits as a float in [0, 1).
#[inline]
fn unit_f64(bits53: u64) -> f64 {
    bits53 as f64 * (1.0 / (1u64 << 53) as f64)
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

/// Direction numbers of one Sobol dimension (Joe and Kuo's construction):
/// primitive polynomial of degree `s` with inner coefficients `a`, initial
/// odd numbers `m`. Entry b is the 32-bit value index bit b contributes.
const fn sobol_directions(s: usize, a: u32, m: [u32; 2]) -> [u32; 32] {
    let mut v = [0u32; 32];
    let mut i = 0;
    while i < 32 {
        if i < s {
            v[i] = m[i] << (31 - i);
        } else {
            let mut x = v[i - s] ^ (v[i - s] >> s);
            let mut k = 1;
            while k < s {
                if (a >> (s - 1 - k)) & 1 == 1 {
                    x ^= v[i - k];
                }
                k += 1;
            }
            v[i] = x;
        }
        i += 1;
    }
    v
}

/// Sobol dimensions 2 and 3 (dimension 1 is the bit-reversed index).
const SOBOL_DIRECTIONS: [[u32; 32]; 2] = [sobol_directions(1, 0, [1, 0]), sobol_directions(2, 1, [1, 3])];

/// For each of dimensions 2 and 3 and each byte of the index, the XOR of
/// the direction numbers of that byte's set bits: four look-ups per point
/// instead of one XOR per set bit (a shuffled index has ~16 of 32 set).
#[cfg(test)]
const SOBOL_BYTE_TABLES: [[[u32; 256]; 4]; 2] =
    [sobol_byte_tables(&SOBOL_DIRECTIONS[0]), sobol_byte_tables(&SOBOL_DIRECTIONS[1])];

/// The same tables of the bit-reversed direction numbers: XOR commutes with
/// reversal, so they give the reversed coordinate directly.
const SOBOL_REVERSED_BYTE_TABLES: [[[u32; 256]; 4]; 2] =
    [sobol_byte_tables(&reversed(SOBOL_DIRECTIONS[0])), sobol_byte_tables(&reversed(SOBOL_DIRECTIONS[1]))];

const fn reversed(mut directions: [u32; 32]) -> [u32; 32] {
    let mut i = 0;
    while i < 32 {
        directions[i] = directions[i].reverse_bits();
        i += 1;
    }
    directions
}

const fn sobol_byte_tables(directions: &[u32; 32]) -> [[u32; 256]; 4] {
    let mut t = [[0u32; 256]; 4];
    let mut byte = 0;
    while byte < 4 {
        let mut v = 0;
        while v < 256 {
            let mut x = 0;
            let mut b = 0;
            while b < 8 {
                if (v >> b) & 1 == 1 {
                    x ^= directions[byte * 8 + b];
                }
                b += 1;
            }
            t[byte][v] = x;
            v += 1;
        }
        byte += 1;
    }
    t
}

/// Coordinate `dim` (0, 1 or 2) of Sobol point `index`, as a 32-bit
/// fraction (the tests' reference; the sampler uses [`sobol_reversed`]).
#[cfg(test)]
fn sobol(index: u32, dim: usize) -> u32 {
    if dim == 0 {
        return index.reverse_bits();
    }
    let t = &SOBOL_BYTE_TABLES[dim - 1];
    let [b0, b1, b2, b3] = index.to_le_bytes();
    t[0][b0 as usize] ^ t[1][b1 as usize] ^ t[2][b2 as usize] ^ t[3][b3 as usize]
}

/// Coordinate `dim` (1 or 2) of Sobol point `index`, bit-reversed.
#[inline]
fn sobol_reversed(index: u32, dim: usize) -> u32 {
    let t = &SOBOL_REVERSED_BYTE_TABLES[dim - 1];
    let [b0, b1, b2, b3] = index.to_le_bytes();
    t[0][b0 as usize] ^ t[1][b1 as usize] ^ t[2][b2 as usize] ^ t[3][b3 as usize]
}

/// Burley's improved Laine–Karras permutation: each output bit is the input
/// bit flipped by a function of the seed and the lower input bits only.
#[inline]
fn laine_karras_permutation(mut x: u32, seed: u32) -> u32 {
    x = x.wrapping_add(seed);
    x ^= x.wrapping_mul(0x6c50_b47c);
    x ^= x.wrapping_mul(0xb82f_1e52);
    x ^= x.wrapping_mul(0xc7af_e638);
    x ^= x.wrapping_mul(0x8d22_f6e6);
    x
}

/// A hash-based nested uniform (Owen) scramble of a 32-bit fraction: each
/// bit flips by a function of the seed and the more significant bits only,
/// so points in one elementary interval stay together in one. The sampler
/// inlines it (see `next_sobol`); this plain form is the tests' reference.
#[cfg(test)]
fn nested_uniform_scramble(x: u32, seed: u32) -> u32 {
    laine_karras_permutation(x.reverse_bits(), seed).reverse_bits()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_key_same_numbers() {
        for sampler in [Sampler::Independent, Sampler::Sobol] {
            let mut a = SampleStream::with_sampler(sampler, 7, 1234, 99);
            let mut b = SampleStream::with_sampler(sampler, 7, 1234, 99);
            for _ in 0..100 {
                assert_eq!(a.next_f64().to_bits(), b.next_f64().to_bits());
                assert_eq!(a.next_2d(), b.next_2d());
                assert_eq!(a.next_3d(), b.next_3d());
            }
        }
    }

    /// The per-pixel shortcut gives the streams `with_sampler` gives.
    #[test]
    fn pixel_streams_are_the_plain_streams() {
        for sampler in [Sampler::Independent, Sampler::Sobol] {
            for (seed, pixel) in [(0u64, 0u64), (9, 77), (u64::MAX, 123_456_789)] {
                let streams = PixelStreams::new(sampler, seed, pixel);
                for sample in [0u64, 1, 1000, u32::MAX as u64, 1 << 32, (5 << 32) + 3] {
                    let mut a = SampleStream::with_sampler(sampler, seed, pixel, sample);
                    let mut b = SampleStream::of_pixel(&streams, sample);
                    for _ in 0..8 {
                        assert_eq!(a.next_2d(), b.next_2d(), "{sampler:?} seed {seed} pixel {pixel} sample {sample}");
                    }
                }
            }
        }
    }

    #[test]
    fn independent_is_the_plain_stream() {
        let mut a = SampleStream::with_sampler(Sampler::Independent, 3, 4, 5);
        let mut b = SampleStream::new(3, 4, 5);
        for _ in 0..20 {
            assert_eq!(a.next_f64().to_bits(), b.next_f64().to_bits());
        }
    }

    #[test]
    fn neighbouring_keys_differ() {
        for sampler in [Sampler::Independent, Sampler::Sobol] {
            let first = |seed, pixel, sample| SampleStream::with_sampler(sampler, seed, pixel, sample).next_f64();
            let base = first(1, 10, 10);
            assert_ne!(base, first(2, 10, 10));
            assert_ne!(base, first(1, 11, 10));
            assert_ne!(base, first(1, 10, 11));
            // Swapping pixel and sample must not collide either.
            assert_ne!(first(1, 3, 5), first(1, 5, 3));
        }
    }

    /// Mean and variance of U[0,1) over 10^6 draws across many keys: the
    /// standard error of the mean is sqrt(1/12/1e6) = 2.9e-4, so 5 sigma is 1.5e-3.
    #[test]
    fn uniform_moments() {
        for sampler in [Sampler::Independent, Sampler::Sobol] {
            let n = 1_000_000u64;
            let (mut sum, mut sum_sq) = (0.0, 0.0);
            for i in 0..n {
                let mut s = SampleStream::with_sampler(sampler, 42, i / 16, i % 16);
                // Skip a draw so Sobol's later dimensions are checked too.
                s.next_2d();
                let u = s.next_f64();
                assert!((0.0..1.0).contains(&u));
                sum += u;
                sum_sq += u * u;
            }
            let mean = sum / n as f64;
            let var = sum_sq / n as f64 - mean * mean;
            assert!((mean - 0.5).abs() < 1.5e-3, "{sampler:?}: mean {mean}");
            // Var of u^2 terms: sd of the variance estimate ~ sqrt(1/180/n) = 7.5e-5.
            assert!((var - 1.0 / 12.0).abs() < 4e-4, "{sampler:?}: variance {var}");
        }
    }

    /// Values stay in [0, 1) at the extremes of the index and seed.
    #[test]
    fn sobol_values_in_unit_interval() {
        for (seed, pixel, sample) in
            [(0, 0, 0), (u64::MAX, u64::MAX, u64::MAX), (1, 2, u32::MAX as u64), (5, 6, 1 << 40)]
        {
            let mut s = SampleStream::with_sampler(Sampler::Sobol, seed, pixel, sample);
            for _ in 0..64 {
                let p = s.next_3d();
                for v in [p.x, p.y, p.z, s.next_f64()] {
                    assert!((0.0..1.0).contains(&v), "{v}");
                }
            }
        }
    }

    /// The unscrambled sequence is Sobol's, in natural (not Gray-code) index
    /// order: dimension 2 from x + 1 (m = 1), dimension 3 from Joe and Kuo's
    /// x² + x + 1 (m = 1, 3); worked by hand from the recurrence.
    #[test]
    fn sobol_points_are_sobols() {
        let frac = |x: u32| x as f64 / 4_294_967_296.0;
        let d: Vec<[f64; 3]> = (0..8).map(|i| [frac(sobol(i, 0)), frac(sobol(i, 1)), frac(sobol(i, 2))]).collect();
        let expect = [
            [0.0, 0.0, 0.0],
            [0.5, 0.5, 0.5],
            [0.25, 0.75, 0.75],
            [0.75, 0.25, 0.25],
            [0.125, 0.625, 0.375],
            [0.625, 0.125, 0.875],
            [0.375, 0.375, 0.625],
            [0.875, 0.875, 0.125],
        ];
        assert_eq!(d, expect);
    }

    /// The stream's draws are the plain construction: shuffle the index by a
    /// nested scramble, take the Sobol point, scramble each coordinate,
    /// centre it in its 2^−32 interval (the reversal shortcuts change nothing).
    #[test]
    fn sobol_draws_follow_the_plain_construction() {
        for (seed, pixel, sample) in [(1u64, 5u64, 0u64), (7, 123_456, 77), (u64::MAX, 3, u32::MAX as u64)] {
            let mut stream = SampleStream::with_sampler(Sampler::Sobol, seed, pixel, sample);
            let key = stream.key;
            for dimension in 0..12u64 {
                let draw_key = mix64(key.wrapping_add(dimension.wrapping_mul(GOLDEN_GAMMA)));
                let shuffled = nested_uniform_scramble(sample as u32, draw_key as u32);
                let seeds = mix64(draw_key ^ 0x5eed_5eed_5eed_5eed);
                let expect = |j: usize, seed: u32| {
                    (nested_uniform_scramble(sobol(shuffled, j), seed) as f64 + 0.5) / 4_294_967_296.0
                };
                if dimension % 3 == 2 {
                    let p = stream.next_3d();
                    assert_eq!(
                        p,
                        DVec3::new(
                            expect(0, seeds as u32),
                            expect(1, (seeds >> 32) as u32),
                            expect(2, mix64(seeds) as u32)
                        )
                    );
                } else {
                    let p = stream.next_2d();
                    assert_eq!(p, DVec2::new(expect(0, seeds as u32), expect(1, (seeds >> 32) as u32)));
                }
            }
        }
    }

    /// The byte tables give the same points as one XOR per set index bit.
    #[test]
    fn sobol_tables_match_direction_numbers() {
        for i in (0..1u64 << 32).step_by(65_537).map(|i| i as u32).chain([u32::MAX, 1, 2, 3]) {
            for dim in 1..3 {
                let by_bits =
                    (0..32).filter(|b| (i >> b) & 1 == 1).fold(0, |x, b| x ^ SOBOL_DIRECTIONS[dim - 1][b as usize]);
                assert_eq!(sobol(i, dim), by_bits, "index {i} dim {dim}");
                assert_eq!(sobol_reversed(i, dim), by_bits.reverse_bits(), "index {i} dim {dim}");
            }
        }
    }

    /// Counts, for one 2D draw of samples `start..start + 2^k` of one pixel,
    /// the points in each cell of the 2^a × 2^(k−a) grids; true when every
    /// cell of every grid holds exactly one (a (0, k, 2)-net).
    fn is_net(sampler: Sampler, pixel: u64, start: u64, k: u32, skip_draws: usize) -> bool {
        let n = 1u64 << k;
        let points: Vec<DVec2> = (start..start + n)
            .map(|i| {
                let mut s = SampleStream::with_sampler(sampler, 9, pixel, i);
                for _ in 0..skip_draws {
                    s.next_2d();
                }
                s.next_2d()
            })
            .collect();
        (0..=k).all(|a| {
            let (nx, ny) = (1u64 << a, 1u64 << (k - a));
            let mut cells = vec![0u32; n as usize];
            for p in &points {
                let (cx, cy) = ((p.x * nx as f64) as u64, (p.y * ny as f64) as u64);
                cells[(cy * nx + cx) as usize] += 1;
            }
            cells.iter().all(|&c| c == 1)
        })
    }

    /// Every aligned block of 2^k samples of a pixel is a (0, k, 2)-net in
    /// each 2D draw (the first, the jitter, and a later one), at several pixels.
    #[test]
    fn sobol_2d_draws_are_stratified() {
        for pixel in [0, 1, 777] {
            for (start, k) in [(0, 4), (0, 8), (256, 8), (1 << 20, 6)] {
                for skip in [0, 3] {
                    assert!(is_net(Sampler::Sobol, pixel, start, k, skip), "pixel {pixel} start {start} k {k}");
                }
            }
        }
    }

    /// The check can fail: independent numbers are not a net.
    #[test]
    fn independent_draws_are_not_stratified() {
        assert!(!is_net(Sampler::Independent, 0, 0, 8, 0));
    }

    /// 1D draws: 2^k aligned samples put one value in each interval of width 2^−k.
    #[test]
    fn sobol_1d_draws_are_stratified() {
        let k = 10;
        let mut cells = vec![0u32; 1 << k];
        for i in 0..1u64 << k {
            let mut s = SampleStream::with_sampler(Sampler::Sobol, 3, 42, i);
            s.next_2d();
            cells[(s.next_f64() * (1 << k) as f64) as usize] += 1;
        }
        assert!(cells.iter().all(|&c| c == 1));
    }

    /// Draws of one sample are not correlated with each other (the padding):
    /// the jitter's x and a later draw's x over 4096 samples of one pixel have
    /// a correlation within 4/√n = 0.06 of zero.
    #[test]
    fn sobol_draws_are_decorrelated() {
        let n = 4096;
        let pairs: Vec<(f64, f64)> = (0..n)
            .map(|i| {
                let mut s = SampleStream::with_sampler(Sampler::Sobol, 1, 5, i);
                let a = s.next_2d().x;
                (a, s.next_2d().x)
            })
            .collect();
        let mean = |f: &dyn Fn(&(f64, f64)) -> f64| pairs.iter().map(f).sum::<f64>() / n as f64;
        let (ma, mb) = (mean(&|p| p.0), mean(&|p| p.1));
        let cov = mean(&|p| (p.0 - ma) * (p.1 - mb));
        let corr = cov / (1.0 / 12.0);
        assert!(corr.abs() < 0.06, "correlation {corr}");
    }

    #[test]
    fn sampler_names_round_trip() {
        for s in [Sampler::Independent, Sampler::Sobol] {
            let json = serde_json::to_string(&s).expect("serialise");
            assert_eq!(json, format!("\"{}\"", s.name()));
            assert_eq!(serde_json::from_str::<Sampler>(&json).expect("parse"), s);
        }
        assert!(serde_json::from_str::<Sampler>("\"halton\"").is_err());
    }
}

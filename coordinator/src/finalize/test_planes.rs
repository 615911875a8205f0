//! Fixed pseudo-random inputs for finalisation's tests: bytes and radiance planes like a transient bin's.

/// Marsaglia's xorshift64: the next state (and output) after `state`.
pub fn xorshift(state: &mut u64) -> u64 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    *state
}

/// `len` radiances over twelve decades (10⁻⁸ to 10⁴), about `black` of
/// them exactly 0, from `seed`: like a transient bin, whose values span
/// many decades and many of whose pixels are black.
pub fn radiances(len: usize, black: f64, seed: u64) -> Vec<f64> {
    let mut state = seed;
    (0..len)
        .map(|_| {
            let u = (xorshift(&mut state) >> 11) as f64 / (1u64 << 53) as f64;
            if u < black { 0.0 } else { 10f64.powf(12.0 * u - 8.0) }
        })
        .collect()
}

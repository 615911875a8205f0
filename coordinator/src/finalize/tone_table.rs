//! The tone curve tabulated: an 8-bit value read off the exposed radiance's float bits, equal to the curve's formula.
//!
//! Tone-mapping every voxel of the movie through the formula (a division
//! and a `powf` per channel) took about 15 % of the samples of a 640 × 480
//! render's finalisation (`perf record`). The curve is monotone
//! (Narkowicz's filmic fit has derivative numerator
//! 1.408x² + 0.7028x + 0.0042 > 0, and the sRGB transfer and rounding keep
//! the order), so each 8-bit value is a range of exposed radiance. The table cuts the radiances that reach neither 0 nor
//! 255 into buckets of 1/256 octave (the float's exponent and its top 8
//! mantissa bits); a bucket holds its value at the bucket's start and the
//! first radiance, found by bisection over the float bits, where the curve
//! steps to the next value. A bucket where the curve steps more than once
//! is marked and takes the formula; at these sizes none does (test
//! `no_bucket_falls_back_to_the_formula`). Radiances beyond the table are 0
//! below it and 255 above it, up to where the formula's own arithmetic
//! overflows; past that, and for NaN, the formula decides.

use super::tonemap::curve;
use std::sync::OnceLock;

/// Buckets per octave, as the top bits of an f64's mantissa.
const BUCKET_BITS: u32 = 8;
/// The table covers [2^LOW_OCTAVE, 2^HIGH_OCTAVE): the curve is 0 below
/// (test `the_curve_is_0_below_its_table_and_255_above`) and 255 above.
const LOW_OCTAVE: i32 = -12;
const HIGH_OCTAVE: i32 = 4;
const LOW: f64 = power_of_two(LOW_OCTAVE);
const HIGH: f64 = power_of_two(HIGH_OCTAVE);
/// Past this, the formula's x² terms come near f64's range: it decides.
const FORMULA_ABOVE: f64 = 1e100;

/// 2^e for a normal f64 exponent, at compile time.
const fn power_of_two(e: i32) -> f64 {
    f64::from_bits(((1023 + e) as u64) << 52)
}

/// A bucket whose value steps more than once takes the formula.
const MIXED: u16 = 256;

/// The tabulated curve (see the module's note).
#[derive(Debug)]
pub struct ToneTable {
    /// The curve's value at each bucket's first radiance, or [`MIXED`].
    base: Vec<u16>,
    /// The first radiance of each bucket at which the curve is `base + 1`
    /// (infinity when it never steps in the bucket).
    step_at: Vec<f64>,
}

/// The exponent-and-top-mantissa bits that index a bucket.
#[inline]
fn bucket_bits(x: f64) -> u64 {
    x.to_bits() >> (52 - BUCKET_BITS)
}

impl ToneTable {
    /// The table, built on first use (4 096 buckets).
    pub fn get() -> &'static ToneTable {
        static TABLE: OnceLock<ToneTable> = OnceLock::new();
        TABLE.get_or_init(ToneTable::build)
    }

    fn build() -> ToneTable {
        // Test `the_curve_is_0_below_its_table_and_255_above`.
        debug_assert!(curve(f64::from_bits(LOW.to_bits() - 1)) == 0 && curve(HIGH) == 255);
        let buckets = (bucket_bits(HIGH) - bucket_bits(LOW)) as usize;
        let (mut base, mut step_at) = (Vec::with_capacity(buckets), Vec::with_capacity(buckets));
        for b in 0..buckets as u64 {
            // The bucket's first and last float, as bits (monotone in the value for x > 0).
            let first = (bucket_bits(LOW) + b) << (52 - BUCKET_BITS);
            let last = first + (1 << (52 - BUCKET_BITS)) - 1;
            let (v0, v1) = (curve(f64::from_bits(first)), curve(f64::from_bits(last)));
            if v1 == v0 {
                base.push(v0.into());
                step_at.push(f64::INFINITY);
            } else if u16::from(v1) == u16::from(v0) + 1 {
                // The first float of the bucket whose value is v0 + 1.
                let (mut lo, mut hi) = (first, last);
                while hi - lo > 1 {
                    let mid = lo + (hi - lo) / 2;
                    if curve(f64::from_bits(mid)) > v0 { hi = mid } else { lo = mid }
                }
                base.push(v0.into());
                step_at.push(f64::from_bits(hi));
            } else {
                base.push(MIXED);
                step_at.push(f64::INFINITY);
            }
        }
        ToneTable { base, step_at }
    }

    /// [`curve`] of exposed radiance `x`, to the bit.
    #[inline]
    pub fn map(&self, x: f64) -> u8 {
        // NaN and negatives go to the formula (0 either way).
        if !(x >= LOW) {
            return if x >= 0.0 { 0 } else { curve(x) };
        }
        if x >= HIGH {
            return if x <= FORMULA_ABOVE { 255 } else { curve(x) };
        }
        let b = (bucket_bits(x) - bucket_bits(LOW)) as usize;
        match self.base[b] {
            MIXED => curve(x),
            v => v as u8 + u8::from(x >= self.step_at[b]),
        }
    }

    /// How many buckets take the formula (tests).
    #[cfg(test)]
    fn mixed_buckets(&self) -> usize {
        self.base.iter().filter(|&&v| v == MIXED).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The formula's own rounding makes it flicker between the two values
    /// within a few floats of a step (51 at most, measured); the table
    /// steps once. Outside this many floats of a step the two must agree.
    const FLICKER_FLOATS: i64 = 64;

    fn nudged(x: f64, floats: i64) -> f64 {
        f64::from_bits((x.to_bits() as i64 + floats) as u64)
    }

    fn steps(table: &ToneTable) -> Vec<f64> {
        table.step_at.iter().copied().filter(|t| t.is_finite()).collect()
    }

    /// What `map` returns outside the table without looking, checked at
    /// the edges (the curve is monotone between them).
    #[test]
    fn the_curve_is_0_below_its_table_and_255_above() {
        assert_eq!(curve(nudged(LOW, -1)), 0);
        assert_eq!((curve(HIGH), curve(FORMULA_ABOVE)), (255, 255));
    }

    #[test]
    fn no_bucket_falls_back_to_the_formula() {
        assert_eq!(ToneTable::get().mixed_buckets(), 0);
    }

    /// Each of the values 1 to 255 starts at one step, where the table goes
    /// up by one; a little way either side the formula agrees with it.
    #[test]
    fn the_table_steps_where_the_formula_does() {
        let table = ToneTable::get();
        let steps = steps(table);
        assert_eq!(steps.len(), 255);
        for (v, &at) in (1..=255u8).zip(&steps) {
            assert_eq!((table.map(nudged(at, -1)), table.map(at)), (v - 1, v), "step to {v} at {at:e}");
            for d in FLICKER_FLOATS..FLICKER_FLOATS + 256 {
                assert_eq!(curve(nudged(at, -d)), v - 1, "{d} floats below the step to {v}");
                assert_eq!(curve(nudged(at, d)), v, "{d} floats above the step to {v}");
            }
        }
    }

    /// Every 7th f32 radiance from below the first step to above the last
    /// (18 octaves), at six exposures: the table equals the formula except
    /// where the formula flickers next to a step. And the special values.
    #[test]
    fn the_table_equals_the_formula_over_f32_radiances() {
        let table = ToneTable::get();
        let steps = steps(table);
        let near_a_step = |x: f64| {
            let i = steps.partition_point(|&s| s <= x);
            let gap = |s: f64| (s.to_bits() as i64 - x.to_bits() as i64).abs();
            [i.checked_sub(1), Some(i)]
                .into_iter()
                .flatten()
                .filter_map(|j| steps.get(j))
                .any(|&s| gap(s) < FLICKER_FLOATS)
        };
        let (from, to) = (2f32.powi(LOW_OCTAVE - 1).to_bits(), 2f32.powi(HIGH_OCTAVE + 1).to_bits());
        let (mut compared, mut flickers) = (0u64, 0u64);
        for exposure in [1.0, 0.1, 3.7e1, 1.0 / 3.0, 6.02e-7, 2.5e6] {
            for bits in (from..to).step_by(7) {
                let x = (f32::from_bits(bits) / exposure as f32) as f64 * exposure;
                compared += 1;
                if table.map(x) != curve(x) {
                    assert!(near_a_step(x), "x = {x:e}: table {} against the formula's {}", table.map(x), curve(x));
                    flickers += 1;
                }
            }
        }
        assert!(compared > 100_000_000 && flickers < 1000, "{flickers} of {compared} values differ");
        for x in [0.0, -0.0, -1.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1e99, 1e101, 1e200, f64::MAX] {
            assert_eq!(table.map(x), curve(x), "x = {x:e}");
        }
        assert_eq!(table.map(f64::INFINITY), 0, "the formula's overflow gives 0; the table keeps it");
    }
}

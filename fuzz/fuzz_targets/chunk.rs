//! Arbitrary bytes as an uploaded EXR chunk, checked against fixed
//! expectations: decoding answers a typed error or the unit's histogram,
//! never panics (the decoder's own `catch_unwind` does not hide a panic
//! here: libFuzzer's panic hook aborts first).
//!
//! Two expectations: the chunk `cargo run -p lux-common --example
//! write_chunk -- OUT.exr` writes (40×24 tile, 120 bins, 3 parts) and the
//! small one it writes with `small` as a second argument (8×4 tile, 6 bins,
//! 2 parts), which the fuzzer mutates much faster. `scripts/fuzz.sh` puts
//! both in the corpus.

#![no_main]

use libfuzzer_sys::fuzz_target;
use lux_common::chunk::{ChunkInfo, decode_chunk};
use lux_common::job::{SampleRange, TileRect, Unit};

fn expectation(small: bool) -> ChunkInfo {
    let unit = Unit {
        index: 5,
        tile: if small {
            TileRect { x0: 32, y0: 16, width: 8, height: 4 }
        } else {
            TileRect { x0: 32, y0: 16, width: 40, height: 24 }
        },
        samples: SampleRange { start: 4, count: 4 },
    };
    ChunkInfo {
        job_id: "example-job".into(),
        unit,
        frame_width: 96,
        frame_height: 72,
        bins: if small { 6 } else { 120 },
    }
}

fuzz_target!(|data: &[u8]| {
    for small in [true, false] {
        let expected = expectation(small);
        if let Ok(hist) = decode_chunk(data, &expected) {
            assert_eq!(hist.rect(), expected.unit.tile);
            assert_eq!(hist.bins(), expected.bins);
            assert!(hist.data().iter().all(|v| v.is_finite() && *v >= 0.0));
        }
    }
});

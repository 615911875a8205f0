//! Arbitrary bytes as an uploaded EXR chunk, checked against fixed
//! expectations: decoding answers a typed error or the unit's histogram,
//! never panics (the decoder's own `catch_unwind` does not hide a panic
//! here: libFuzzer's panic hook aborts first). The checks a coordinator
//! keeps uploads by (`validate_chunk`) and reads them back with
//! (`add_chunk_bins`, which reads only some parts) must accept what the
//! decoder accepts (the first exactly that), and read the same values.
//!
//! Two expectations: the chunk `cargo run -p lux-common --example
//! write_chunk -- OUT.exr` writes (40×24 tile, 120 bins, 3 parts) and the
//! small one it writes with `small` as a second argument (8×4 tile, 6 bins,
//! 2 parts), which the fuzzer mutates much faster. `scripts/fuzz.sh` puts
//! both in the corpus.

#![no_main]

use libfuzzer_sys::fuzz_target;
use lux_common::chunk::{ChunkInfo, add_chunk_bins, decode_chunk, validate_chunk};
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
        let decoded = decode_chunk(data, &expected);
        assert_eq!(validate_chunk(data, &expected).is_ok(), decoded.is_ok());
        // The middle bins, across a part boundary where there is one.
        let (first, count) = (expected.bins / 3, expected.bins / 2);
        let stride = count as usize * 3;
        let mut sums = vec![0.0; expected.unit.tile.pixel_count() * stride];
        let added = add_chunk_bins(std::io::Cursor::new(data), &expected, first..first + count, &mut sums);
        if let Ok(hist) = decoded {
            // (Not the converse: the parts it does not read are not checked.)
            assert!(added.is_ok(), "{added:?}");
            assert_eq!(hist.rect(), expected.unit.tile);
            assert_eq!(hist.bins(), expected.bins);
            assert!(hist.data().iter().all(|v| v.is_finite() && *v >= 0.0));
            for (px, record) in hist.data().chunks_exact(hist.pixel_stride()).enumerate() {
                assert_eq!(&sums[px * stride..][..stride], &record[first as usize * 3..][..stride]);
            }
        }
    }
});

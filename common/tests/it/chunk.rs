//! The EXR chunk codec: exact round trip, and one typed error per malformed case (ARCHITECTURE.md, "The EXR chunk").

use exr::prelude::*;
use lux_common::chunk::{
    CHUNK_ATTRIBUTE, ChunkError, ChunkImage, ChunkInfo, ChunkSummary, add_chunk_bins, chunk_image, decode_chunk,
    encode_chunk, validate_chunk, write_chunk_image,
};
use lux_common::histogram::TileHistogram;
use lux_common::job::{SampleRange, TileRect, Unit};

const TILE: TileRect = TileRect { x0: 64, y0: 128, width: 20, height: 12 };
const BINS: u32 = 30;

fn info() -> ChunkInfo {
    ChunkInfo {
        job_id: "j-3f2a".into(),
        unit: Unit { index: 17, tile: TILE, samples: SampleRange { start: 32, count: 16 } },
        frame_width: 640,
        frame_height: 480,
        bins: BINS,
    }
}

/// A histogram of f32-representable values, a few of them zero.
fn histogram() -> TileHistogram {
    let mut h = TileHistogram::new(TILE, BINS);
    for (i, v) in h.data_mut().iter_mut().enumerate() {
        *v = if i % 7 == 0 { 0.0 } else { ((i as f32 * 0.731).sin().abs() * 1e3) as f64 };
    }
    h.dropped = 3;
    h
}

/// The decoder's error; the coordinator's checks without a histogram
/// ([`validate_chunk`], and [`add_chunk_bins`] for every bin) must refuse
/// the same bytes with the same error (a `Malformed` one may word itself
/// differently: the two read the file through different exr calls).
fn decode_err(bytes: &[u8]) -> ChunkError {
    let err = decode_chunk(bytes, &info()).expect_err("must be rejected");
    let mut sums = vec![0.0; TILE.pixel_count() * BINS as usize * 3];
    for other in [
        validate_chunk(bytes, &info()).expect_err("validate_chunk must reject it too"),
        add_chunk_bins(std::io::Cursor::new(bytes), &info(), 0..BINS, &mut sums)
            .expect_err("add_chunk_bins must reject it too"),
    ] {
        match (&err, &other) {
            (ChunkError::Malformed(_), ChunkError::Malformed(_)) => {}
            _ => assert_eq!(other, err),
        }
    }
    err
}

/// Builds the encoder's image, lets `change` alter it, and writes it.
fn altered(change: impl FnOnce(&mut ChunkImage)) -> Vec<u8> {
    let mut image = chunk_image(&histogram(), &info(), 10).expect("image");
    change(&mut image);
    write_chunk_image(&image).expect("write")
}

fn channel_mut<'a>(image: &'a mut ChunkImage, name: &str) -> &'a mut AnyChannel<FlatSamples> {
    image
        .layer_data
        .iter_mut()
        .flat_map(|l| l.channel_data.list.iter_mut())
        .find(|c| c.name == *name)
        .expect("channel exists")
}

#[test]
fn round_trip_is_exact() {
    for shard_bins in [BINS, 7, 1] {
        let bytes = encode_chunk(&histogram(), &info(), shard_bins).expect("encode");
        let decoded = decode_chunk(&bytes, &info()).expect("decode");
        assert_eq!(decoded, histogram(), "shard size {shard_bins}");
    }
}

/// What the coordinator keeps and reads back: any range of bins, within
/// one part or across parts, adds exactly the decoded histogram's values
/// (f32 to f64 is exact, and each sum starts from the same value).
#[test]
fn bins_added_from_the_chunk_equal_the_decoded_histogram() {
    let hist = histogram();
    for shard_bins in [BINS, 7, 1] {
        let bytes = encode_chunk(&hist, &info(), shard_bins).expect("encode");
        assert_eq!(validate_chunk(&bytes, &info()), Ok(ChunkSummary { dropped: 3 }));
        for (first, count) in [(0, BINS), (0, 7), (7, 7), (5, 11), (29, 1), (13, 17)] {
            let stride = count as usize * 3;
            let mut sums: Vec<f64> = (0..TILE.pixel_count() * stride).map(|i| i as f64 * 0.5).collect();
            let start = sums.clone();
            let dropped =
                add_chunk_bins(std::io::Cursor::new(&bytes), &info(), first..first + count, &mut sums).expect("add");
            assert_eq!(dropped, 3);
            for (px, record) in hist.data().chunks_exact(hist.pixel_stride()).enumerate() {
                for j in 0..stride {
                    let want = start[px * stride + j] + record[first as usize * 3 + j];
                    assert_eq!(sums[px * stride + j], want, "shards of {shard_bins}, bins {first}+{count}, pixel {px}");
                }
            }
        }
        let mut wrong = vec![0.0; 5];
        assert!(matches!(
            add_chunk_bins(std::io::Cursor::new(&bytes), &info(), 0..2, &mut wrong),
            Err(ChunkError::Malformed(_))
        ));
        assert!(matches!(
            add_chunk_bins(std::io::Cursor::new(&bytes), &info(), 30..31, &mut wrong),
            Err(ChunkError::Malformed(_))
        ));
    }
}

/// Corrupt bytes anywhere in a chunk: the checks without a histogram accept
/// exactly what the decoder accepts (fixed seed; flips in the compressed
/// data are caught by zlib's checksum or the value checks, or are harmless).
#[test]
fn validation_accepts_what_the_decoder_accepts_under_byte_flips() {
    let bytes = encode_chunk(&histogram(), &info(), 7).expect("encode");
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let (mut disagreements, mut rejected) = (Vec::new(), 0);
    for _ in 0..400 {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        let at = (state >> 33) as usize % bytes.len();
        let mut bad = bytes.clone();
        bad[at] ^= 1 << ((state >> 29) & 7);
        let decoded = decode_chunk(&bad, &info());
        let validated = validate_chunk(&bad, &info());
        rejected += decoded.is_err() as usize;
        if decoded.is_ok() != validated.is_ok() {
            disagreements.push((at, decoded.err(), validated.err()));
        }
    }
    assert!(disagreements.is_empty(), "{disagreements:?}");
    assert!(rejected > 40, "only {rejected} of 400 flips were refused: the flips miss the file");
}

#[test]
fn chunk_is_plain_openexr_with_documented_layout() {
    let bytes = encode_chunk(&histogram(), &info(), 10).expect("encode");
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .all_layers()
        .all_attributes()
        .from_buffered(std::io::Cursor::new(bytes))
        .expect("any EXR reader");
    assert_eq!(image.layer_data.len(), 3, "one part per 10-bin shard");
    assert_eq!(image.attributes.display_window.size, Vec2(640, 480));
    let first = &image.layer_data[0];
    assert_eq!(first.attributes.layer_position, Vec2(64, 128));
    assert_eq!(first.size, Vec2(20, 12));
    assert_eq!(first.attributes.layer_name, Some(Text::from("bins_0-9")));
    assert_eq!(first.encoding.compression, Compression::ZIP16);
    let names: Vec<String> = first.channel_data.list.iter().map(|c| c.name.to_string()).collect();
    assert_eq!(names.len(), 30);
    assert!(names.contains(&"t0000.R".to_string()) && names.contains(&"t0009.B".to_string()));
    let Some(AttributeValue::TextVector(fields)) = first.attributes.other.get(&Text::from(CHUNK_ATTRIBUTE)) else {
        panic!("lux.chunk attribute missing");
    };
    let fields: Vec<String> = fields.iter().map(|t| t.to_string()).collect();
    assert_eq!(
        fields,
        [
            "job=j-3f2a",
            "unit=17",
            "sampleStart=32",
            "sampleCount=16",
            "bins=30",
            "dropped=3",
            "firstBin=0",
            "binCount=10"
        ]
    );
}

#[test]
fn wrong_data_window_is_rejected() {
    let mut moved = info();
    moved.unit.tile = TileRect { x0: 0, ..TILE };
    let mut other = TileHistogram::new(moved.unit.tile, BINS);
    other.data_mut().copy_from_slice(histogram().data());
    let bytes = encode_chunk(&other, &moved, 10).expect("encode");
    assert!(matches!(decode_err(&bytes), ChunkError::DataWindow { .. }));
}

#[test]
fn wrong_frame_is_rejected() {
    let mut expected = info();
    expected.frame_width = 320;
    let bytes = encode_chunk(&histogram(), &info(), 10).expect("encode");
    assert!(matches!(decode_chunk(&bytes, &expected), Err(ChunkError::DisplayWindow { .. })));
}

#[test]
fn missing_channel_is_rejected() {
    let bytes = altered(|image| {
        let list = &mut image.layer_data[0].channel_data.list;
        list.retain(|c| c.name != *"t0003.G");
    });
    assert_eq!(decode_err(&bytes), ChunkError::MissingChannel("t0003.G".into()));
}

#[test]
fn extra_channel_is_rejected() {
    let bytes = altered(|image| {
        let layer = &mut image.layer_data[1];
        let n = layer.size.area();
        layer.channel_data.list.push(AnyChannel::new("t0042.R", FlatSamples::F32(vec![0.0; n])));
        layer.channel_data.list.sort_by(|a, b| a.name.cmp(&b.name));
    });
    assert_eq!(decode_err(&bytes), ChunkError::UnexpectedChannel("t0042.R".into()));
}

#[test]
fn half_float_channel_is_rejected() {
    let bytes = altered(|image| {
        let c = channel_mut(image, "t0001.R");
        let FlatSamples::F32(v) = &c.sample_data else { unreachable!() };
        c.sample_data = FlatSamples::F16(v.iter().map(|&x| f16::from_f32(x)).collect());
    });
    assert!(matches!(decode_err(&bytes), ChunkError::ChannelType { channel, .. } if channel == "t0001.R"));
}

#[test]
fn non_finite_value_is_rejected() {
    for bad in [f32::NAN, f32::INFINITY] {
        let bytes = altered(|image| {
            let FlatSamples::F32(v) = &mut channel_mut(image, "t0012.B").sample_data else { unreachable!() };
            v[2 * 20 + 5] = bad;
        });
        assert_eq!(decode_err(&bytes), ChunkError::NonFinite { channel: "t0012.B".into(), x: 5, y: 2 });
    }
}

#[test]
fn negative_value_is_rejected() {
    let bytes = altered(|image| {
        let FlatSamples::F32(v) = &mut channel_mut(image, "t0020.G").sample_data else { unreachable!() };
        v[11 * 20 + 19] = -0.5;
    });
    assert_eq!(decode_err(&bytes), ChunkError::Negative { channel: "t0020.G".into(), x: 19, y: 11, value: -0.5 });
}

#[test]
fn truncated_bytes_are_rejected() {
    let bytes = encode_chunk(&histogram(), &info(), 10).expect("encode");
    for keep in [0, 3, 100, bytes.len() / 2, bytes.len() - 1] {
        assert!(matches!(decode_err(&bytes[..keep]), ChunkError::Malformed(_)), "truncated to {keep} bytes");
    }
}

#[test]
fn non_exr_body_is_rejected() {
    assert!(matches!(decode_err(b"\x89PNG\r\n\x1a\n not an exr at all"), ChunkError::Malformed(_)));
    assert!(matches!(decode_err(&[0u8; 4096]), ChunkError::Malformed(_)));
}

#[test]
fn mismatched_attributes_are_rejected() {
    let bytes = encode_chunk(&histogram(), &info(), 10).expect("encode");
    let cases: Vec<(&str, ChunkInfo)> = vec![
        ("job", ChunkInfo { job_id: "another-job".into(), ..info() }),
        ("unit", ChunkInfo { unit: Unit { index: 18, ..info().unit }, ..info() }),
        (
            "sampleStart",
            ChunkInfo { unit: Unit { samples: SampleRange { start: 48, count: 16 }, ..info().unit }, ..info() },
        ),
        (
            "sampleCount",
            ChunkInfo { unit: Unit { samples: SampleRange { start: 32, count: 8 }, ..info().unit }, ..info() },
        ),
        ("bins", ChunkInfo { bins: 31, ..info() }),
    ];
    for (name, expected) in cases {
        match decode_chunk(&bytes, &expected) {
            Err(ChunkError::AttributeMismatch { name: found, .. }) => assert_eq!(found, name),
            other => panic!("{name}: {other:?}"),
        }
    }
}

#[test]
fn missing_attribute_is_rejected() {
    let bytes = altered(|image| {
        let Some(AttributeValue::TextVector(fields)) =
            image.layer_data[1].attributes.other.get_mut(&Text::from(CHUNK_ATTRIBUTE))
        else {
            panic!("lux.chunk attribute missing");
        };
        fields.retain(|t| !t.to_string().starts_with("sampleCount="));
    });
    assert_eq!(decode_err(&bytes), ChunkError::MissingAttribute { name: "sampleCount".into() });
    let bytes = altered(|image| {
        image.layer_data[2].attributes.other.clear();
    });
    assert_eq!(decode_err(&bytes), ChunkError::MissingAttribute { name: CHUNK_ATTRIBUTE.into() });
}

#[test]
fn lossy_compression_is_rejected() {
    let bytes = altered(|image| {
        for layer in image.layer_data.iter_mut() {
            layer.encoding.compression = Compression::PXR24;
        }
    });
    assert!(matches!(decode_err(&bytes), ChunkError::LossyCompression(_)));
}

#[test]
fn overlapping_shards_are_rejected() {
    let bytes = altered(|image| {
        let second = image.layer_data[1].clone();
        image.layer_data[2] = Layer {
            attributes: LayerAttributes { layer_name: Some(Text::from("copy")), ..second.attributes.clone() },
            ..second
        };
    });
    assert_eq!(decode_err(&bytes), ChunkError::ShardCoverage { bins: BINS });
}

/// Hostile input: a part whose `firstBin` or `binCount` is near
/// u64::MAX made `first + count` overflow, a panic (caught, and reported as
/// "the EXR decoder failed") in debug builds and a wrapped sum in release.
/// Found by reading the decoder while writing the fuzz target; each such
/// input must be the typed coverage error.
#[test]
fn shard_range_overflow_is_a_coverage_error_not_a_panic() {
    for (first, count) in [(u64::MAX, 1), (1, u64::MAX), (u64::MAX, u64::MAX), (u32::MAX as u64, 1)] {
        let bytes = altered(|image| {
            let Some(AttributeValue::TextVector(fields)) =
                image.layer_data[0].attributes.other.get_mut(&Text::from(CHUNK_ATTRIBUTE))
            else {
                panic!("lux.chunk attribute missing");
            };
            for field in fields.iter_mut() {
                let text = field.to_string();
                if text.starts_with("firstBin=") {
                    *field = Text::from(format!("firstBin={first}").as_str());
                } else if text.starts_with("binCount=") {
                    *field = Text::from(format!("binCount={count}").as_str());
                }
            }
        });
        assert_eq!(decode_err(&bytes), ChunkError::ShardCoverage { bins: BINS }, "firstBin {first}, binCount {count}");
    }
}

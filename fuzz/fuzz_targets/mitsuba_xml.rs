//! Arbitrary bytes as a Mitsuba XML scene: parsing answers a typed error
//! (naming a line) or a scene spec, never panics. Mesh files are looked up
//! in a directory that does not exist, so every mesh is an error too.

#![no_main]

use libfuzzer_sys::fuzz_target;
use lux_common::scene::FsAssets;
use lux_common::scene_file::parse_mitsuba;
use std::collections::BTreeMap;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let assets = FsAssets { root: "/nonexistent-lux-fuzz".into() };
        let mut defines = BTreeMap::new();
        defines.insert("spp".to_string(), "4".to_string());
        if let Ok(loaded) = parse_mitsuba(text, "fuzz.xml", &defines, &assets) {
            let _ = loaded.defaults.apply_to(&Default::default());
            let _ = loaded.scene.validate_with(&assets);
        }
    }
});

//! Loads a scene file (JSON or Mitsuba XML) and prints it as our JSON scene,
//! with the settings the file implies on stderr:
//! `cargo run -p lux-common --example scene_to_json -- scenes/cornell-box.xml [name=value ...]`.

use std::collections::BTreeMap;

fn main() {
    let mut args = std::env::args().skip(1);
    let Some(path) = args.next() else {
        eprintln!("usage: scene_to_json FILE [name=value ...]");
        std::process::exit(2);
    };
    let defines: BTreeMap<String, String> =
        args.filter_map(|a| a.split_once('=').map(|(k, v)| (k.to_string(), v.to_string()))).collect();
    match lux_common::scene_file::load(std::path::Path::new(&path), &defines) {
        Ok(loaded) => {
            for w in &loaded.warnings {
                eprintln!("warning: {w}");
            }
            eprintln!("{:?}", loaded.defaults);
            println!("{}", serde_json::to_string_pretty(&loaded.scene).expect("a scene serialises"));
        }
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    }
}

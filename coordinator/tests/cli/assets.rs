//! Mesh scenes across the cluster: `lux submit` uploads each mesh by hash,
//! workers fetch and verify it, and the movie equals the local render; a
//! mesh whose bytes are not what the path names, or not a mesh, is refused
//! and nothing is stored.

use crate::cluster::{fetch, local_reference, submit};
use crate::support::*;
use std::time::Duration;

/// The shipped Cornell box (Mitsuba XML with OBJ and PLY meshes), tiny.
fn cornell(scene: &str) -> Vec<String> {
    [
        "--scene",
        scene,
        "--width",
        "24",
        "--height",
        "24",
        "--spp",
        "4",
        "--batch-spp",
        "2",
        "--tile",
        "12",
        "--bins",
        "40",
        "--no-video",
        "--quiet",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

#[test]
fn a_mesh_scene_renders_on_workers_as_it_does_locally() {
    let dir = temp_dir("assets-cornell");
    let scene = std::fs::canonicalize("../scenes/cornell-box.xml").expect("the shipped Cornell box");
    let flags = cornell(scene.to_str().expect("utf-8 path"));
    let flags: Vec<&str> = flags.iter().map(String::as_str).collect();
    let port = free_port();
    let data = dir.join("data");
    let _coordinator = start_coordinator(port, &data, &[]);
    let _worker = start_worker(port);
    let job = submit(port, &flags);
    wait_done(port, &job, Duration::from_secs(120));
    fetch(port, &job, &dir.join("fetched"));
    let local = local_reference(&dir, &flags);
    assert!(local.iter().any(|bin| bin.iter().any(|&v| v > 0.0)), "the Cornell box is lit");
    assert_same_movie(&read_volume(&dir.join("fetched")), &local);
    // Each mesh file is stored once, under its hash.
    let stored = std::fs::read_dir(data.join("assets")).expect("assets").count();
    let files = std::fs::read_dir("../scenes/meshes").expect("meshes").count();
    assert!(stored >= 1 && stored <= files, "{stored} assets for {files} mesh files");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn wrong_hash_or_hostile_mesh_is_refused_and_nothing_is_stored() {
    let dir = temp_dir("assets-hostile");
    let port = free_port();
    let data = dir.join("data");
    let _coordinator = start_coordinator(port, &data, &[]);
    let c = client(port);
    let obj = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n".to_vec();
    let sha = lux_common::scene::sha256_hex(&obj);
    let cases: Vec<(String, Vec<u8>, u16)> = vec![
        // The body is not the file the path names.
        (sha.clone(), b"v 0 0 0\n".to_vec(), 422),
        // Not a hash at all, and a traversal attempt.
        ("../../etc/passwd".into(), obj.clone(), 404),
        ("ABC".into(), obj.clone(), 404),
    ];
    let hostile: Vec<&[u8]> = vec![
        b"v 0 0 0\nv 1 0 0\nf 1 2 9\n",            // an index past the vertices
        b"v nan 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", // a NaN vertex
        b"ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\n", // an absurd count, truncated
    ];
    let mut cases = cases;
    for h in hostile {
        cases.push((lux_common::scene::sha256_hex(h), h.to_vec(), 422));
    }
    for (path, body, expected) in &cases {
        let answer = c.put_bytes(&format!("/v1/assets/{path}"), body).expect("answer");
        assert_eq!(answer.status, *expected, "PUT /v1/assets/{path}: {}", lux_api::error_text(&answer));
    }
    let assets = data.join("assets");
    assert!(!assets.exists() || std::fs::read_dir(&assets).expect("dir").count() == 0, "nothing stored");
    // The real file is stored once; a second upload writes nothing.
    assert_eq!(c.put_bytes(&format!("/v1/assets/{sha}"), &obj).expect("put").status, 201);
    assert_eq!(c.put_bytes(&format!("/v1/assets/{sha}"), &obj).expect("put").status, 200);
    assert_eq!(c.asset(&sha).expect("get"), obj);
    assert_eq!(std::fs::read_dir(&assets).expect("dir").count(), 1);
    let _ = std::fs::remove_dir_all(&dir);
}

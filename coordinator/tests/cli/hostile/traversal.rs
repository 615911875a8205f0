//! Path traversal through job ids, unit indices, lease ids and output names: nothing outside a job's outputs is reachable.

use super::*;

/// Everything under the test's directory: the store and, beside it, a
/// directory with a secret that no request may read or change.
pub(super) fn outside_and_store(s: &TestServer) -> Vec<(String, Vec<u8>)> {
    snapshot_dir(s.data.parent().expect("test dir"))
}

pub(super) const SECRET: &str = "the secret outside the data directory";

pub(super) fn place_secret(s: &TestServer) -> std::path::PathBuf {
    let outside = s.data.parent().expect("test dir").join("outside");
    std::fs::create_dir_all(&outside).expect("outside dir");
    let secret = outside.join("secret.txt");
    std::fs::write(&secret, SECRET).expect("secret");
    secret
}

pub(super) fn assert_no_leak(a: &Raw, what: &str) {
    let text = String::from_utf8_lossy(&a.body);
    assert!(a.status >= 400 && a.status < 500, "{what}: {} {text}", a.status);
    for leak in [SECRET, "root:", "\"shard_bins\""] {
        assert!(!text.contains(leak), "{what} leaked {leak:?}: {text}");
    }
}

/// Hostile job ids and unit indices, raw and percent-encoded, on every
/// route that takes them: each is a 4xx that reads nothing and writes
/// nothing outside (or inside) the data directory.
#[test]
fn hostile_job_ids_and_unit_indices_reach_nothing() {
    let s = TestServer::start("hostile-ids", config());
    let (job, _) = s.small_job(Some(TOKEN));
    place_secret(&s);
    let long = "a".repeat(5000);
    let ids = [
        "..",
        "../../etc/passwd",
        "..%2F..%2F..%2Fetc%2Fpasswd",
        "%2e%2e%2f%2e%2e%2fetc%2fpasswd",
        "%2e%2e",
        "%2Fetc%2Fpasswd",
        "..%5C..%5Coutside%5Csecret.txt",
        "..\\..\\outside",
        "%00",
        &format!("{job}%00"),
        &format!("{job}%2F..%2F{job}"),
        &format!("..%2F{job}"),
        &job.to_uppercase(),
        "..%2F..%2Foutside",
        &long,
    ];
    let before = outside_and_store(&s);
    for route in route_table().iter().filter(|r| r.path.contains("{id}")) {
        for id in ids {
            let path = concrete(route, id);
            let a = raw(&s.base, &request(route.method.as_str(), &path, Some(&bearer()), "", b"x"));
            assert_no_leak(&a, &format!("{} {}", route.method, &path[..path.len().min(120)]));
        }
    }
    for unit in ["-1", "4294967296", "0x1", "%2e%2e", "..%2F0", "0%00", "1e3", " 0", "+0", &long] {
        let path = format!("/v1/jobs/{job}/units/{unit}");
        let a = raw(&s.base, &request("PUT", &path, Some(&bearer()), "", b"garbage"));
        assert_no_leak(&a, &format!("PUT {}", &path[..path.len().min(120)]));
    }
    for lease in ["..%2F..%2Fetc%2Fpasswd", "%00", &long] {
        let path = format!("/v1/leases/{lease}/heartbeat");
        let a = raw(&s.base, &request("POST", &path, Some(&bearer()), "", b""));
        assert_no_leak(&a, &format!("POST {}", &path[..path.len().min(120)]));
    }
    assert_eq!(outside_and_store(&s), before, "a hostile id changed a file");
}

/// A finished one-unit job, to download from.
pub(super) fn done_job(s: &TestServer) -> String {
    let mut spec = JobSpec { tile: 16, ..Default::default() };
    spec.settings.width = 16;
    spec.settings.height = 16;
    spec.settings.spp = 1;
    spec.settings.bins = 4;
    let job = s.submit(&spec, Some(TOKEN));
    let unit = spec.validate().expect("valid").units()[0];
    let chunk = {
        let valid = spec.validate().expect("valid");
        let hist = lux_common::render::render_unit(&valid.scene, &valid.settings, &unit).expect("render");
        let info =
            lux_common::chunk::ChunkInfo { job_id: job.clone(), unit, frame_width: 16, frame_height: 16, bins: 4 };
        lux_common::chunk::encode_chunk(&hist, &info, 4).expect("encode")
    };
    let a = s.client(Some(TOKEN)).put_bytes(&format!("/v1/jobs/{job}/units/0"), &chunk).expect("upload");
    assert_eq!(a.status, 200, "{}", String::from_utf8_lossy(&a.body));
    for _ in 0..600 {
        let a = s.client(Some(TOKEN)).get(&format!("/v1/jobs/{job}")).expect("status");
        let v: serde_json::Value = serde_json::from_slice(&a.body).expect("json");
        match v["phase"].as_str() {
            Some("done") => return job,
            Some("rendering" | "finalizing") => std::thread::sleep(Duration::from_millis(50)),
            _ => panic!("job {job}: {v}"),
        }
    }
    panic!("job {job} did not finish in 30 s");
}

/// Output names that try to leave the job's output directory, raw,
/// percent-encoded, absolute, with backslashes, NUL or a 5000-byte name,
/// and symbolic links placed in the output directory pointing outside it:
/// none reads a byte from outside, none is listed, nothing changes.
#[test]
fn output_downloads_cannot_leave_the_output_directory() {
    let s = TestServer::start("hostile-outputs", config());
    let job = done_job(&s);
    let secret = place_secret(&s);
    let out = s.data.join("jobs").join(&job).join("out");
    // The test can fail: a plain output downloads.
    let a = raw(&s.base, &request("GET", &format!("/v1/jobs/{job}/outputs/render.json"), Some(&bearer()), "", b""));
    assert_eq!(a.status, 200, "{}", a.head);
    // Links a hostile process (or a careless operator) could leave there.
    std::os::unix::fs::symlink(&secret, out.join("leak.txt")).expect("symlink");
    std::os::unix::fs::symlink("../job.json", out.join("job.json")).expect("symlink");
    std::os::unix::fs::symlink(secret.parent().expect("outside"), out.join("frames").join("outside")).expect("symlink");
    std::os::unix::fs::symlink("/", out.join("root")).expect("symlink");
    let long = "b".repeat(5000);
    let names = [
        "../job.json",
        "..%2Fjob.json",
        "%2e%2e/job.json",
        "%2e%2e%2fjob.json",
        "frames/../../job.json",
        "frames%2F..%2F..%2Fjob.json",
        "frames%5C..%5C..%5Cjob.json",
        "..%5Cjob.json",
        "%2Fetc%2Fpasswd",
        "/etc/passwd",
        "%2e%2e%2f%2e%2e%2f%2e%2e%2f%2e%2e%2f%2e%2e%2f%2e%2e%2f%2e%2e%2fetc%2fpasswd",
        "render.json%00.png",
        "%00",
        "./render.json",
        ".%2Frender.json",
        "frames//frame_0000.png",
        "leak.txt",
        "job.json",
        "frames/outside/secret.txt",
        "root/etc/passwd",
        "root",
        "frames",
        &long,
    ];
    let before = outside_and_store(&s);
    for name in names {
        let path = format!("/v1/jobs/{job}/outputs/{name}");
        let a = raw(&s.base, &request("GET", &path, Some(&bearer()), "", b""));
        assert_no_leak(&a, &format!("GET {}", &path[..path.len().min(120)]));
    }
    let a = raw(&s.base, &request("GET", &format!("/v1/jobs/{job}/outputs"), Some(&bearer()), "", b""));
    assert_eq!(a.status, 200);
    let listing: serde_json::Value = serde_json::from_slice(&a.body).expect("json");
    let files: Vec<&str> = listing["files"].as_array().expect("files").iter().filter_map(|f| f.as_str()).collect();
    assert!(files.contains(&"render.json"), "{files:?}");
    for f in &files {
        assert!(
            !["leak.txt", "job.json", "root"].contains(f) && !f.contains("outside") && !f.starts_with("root/"),
            "{f} is listed"
        );
    }
    assert_eq!(outside_and_store(&s), before, "a download changed a file");
}

//! Bad input over HTTP (ARCHITECTURE.md, invariant 5): each request gets a 4xx naming
//! what was wrong and leaves the store byte-for-byte unchanged. The server
//! runs in-process (the same `run` as `lux serve`) on a loopback port.

use crate::cluster::snapshot_dir;
use crate::support::temp_dir;
use lux_api::{Answer, Client, error_text};
use lux_common::chunk::{ChunkInfo, encode_chunk};
use lux_common::histogram::TileHistogram;
use lux_common::job::{JobSpec, TileRect, Unit};
use lux_common::render::render_unit;
use lux_coordinator::service::{AppState, ServerConfig, run};
use lux_coordinator::state::Registry;
use lux_coordinator::store::Store;
use std::path::PathBuf;

pub(crate) struct TestServer {
    pub(crate) base: String,
    pub(crate) data: PathBuf,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl TestServer {
    pub(crate) fn start(name: &str, config: ServerConfig) -> TestServer {
        let data = temp_dir(name).join("data");
        let registry = Registry::open(Store::open(&data).expect("store")).expect("registry");
        let state = AppState::new(registry, &config);
        let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
        let (tx, rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || {
            let runtime =
                tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("runtime");
            runtime.block_on(async move {
                let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
                tx.send(listener.local_addr().expect("addr")).expect("send addr");
                run(listener, state, config, async {
                    let _ = stopped.await;
                })
                .await
                .expect("serve");
            });
        });
        let addr = rx.recv().expect("server address");
        TestServer { base: format!("http://{addr}"), data, stop: Some(stop), thread: Some(thread) }
    }

    pub(crate) fn client(&self, token: Option<&str>) -> Client {
        Client::new(&self.base, token.map(String::from))
    }

    /// Submits a small job (9 tiles × 2 batches, 20 bins) and returns its id.
    pub(crate) fn small_job(&self, token: Option<&str>) -> (String, JobSpec) {
        let mut spec = JobSpec { tile: 16, batch_spp: Some(2), ..Default::default() };
        spec.settings.width = 48;
        spec.settings.height = 36;
        spec.settings.spp = 4;
        spec.settings.bins = 20;
        spec.settings.dt_ps = 200.0;
        (self.submit(&spec, token), spec)
    }

    /// Submits `spec` (asserting 201) and returns the job id.
    pub(crate) fn submit(&self, spec: &JobSpec, token: Option<&str>) -> String {
        let a = self.client(token).post_json("/v1/jobs", spec).expect("submit");
        assert_eq!(a.status, 201, "{}", error_text(&a));
        let v: serde_json::Value = serde_json::from_slice(&a.body).expect("json");
        v["id"].as_str().expect("id").to_string()
    }
}

impl Drop for TestServer {
    fn drop(&mut self) {
        if let Some(stop) = self.stop.take() {
            let _ = stop.send(());
        }
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        if let Some(dir) = self.data.parent() {
            let _ = std::fs::remove_dir_all(dir);
        }
    }
}

/// Sends `request`, asserts the status and that the error message contains
/// `needle`, and that the store did not change.
pub(crate) fn rejected(server: &TestServer, status: u16, needle: &str, request: impl FnOnce() -> Answer) {
    let before = snapshot_dir(&server.data);
    let answer = request();
    let message = error_text(&answer);
    assert_eq!(answer.status, status, "expected {status}, got {}: {message}", answer.status);
    assert!(message.contains(needle), "message {message:?} does not mention {needle:?}");
    assert_eq!(snapshot_dir(&server.data), before, "a rejected request changed the store");
}

/// The chunk of unit `traced` (its tile, samples and index), carrying `bins` bins.
pub(crate) fn chunk_for(spec: &JobSpec, job: &str, traced: Unit, bins: u32) -> Vec<u8> {
    let valid = spec.validate().expect("valid");
    let hist = if bins == valid.settings.bins().count() {
        render_unit(&valid.scene, &valid.settings, &traced).expect("render")
    } else {
        TileHistogram::new(traced.tile, bins)
    };
    let info = ChunkInfo { job_id: job.into(), unit: traced, frame_width: 48, frame_height: 36, bins };
    encode_chunk(&hist, &info, 20).expect("encode")
}

#[test]
fn malformed_job_json_is_400() {
    let s = TestServer::start("http-malformed", ServerConfig::default());
    rejected(&s, 400, "JSON", || {
        let agent = ureq::Agent::config_builder().http_status_as_error(false).build().new_agent();
        let mut resp = agent
            .post(format!("{}/v1/jobs", s.base))
            .header("Content-Type", "application/json")
            .send(&b"{\"settings\": {\"width\": 10,"[..])
            .expect("send");
        Answer { status: resp.status().as_u16(), body: resp.body_mut().read_to_vec().expect("body") }
    });
}

#[test]
fn invalid_settings_are_422_and_name_the_field() {
    let s = TestServer::start("http-settings", ServerConfig::default());
    let cases = [
        (serde_json::json!({"settings": {"width": 0}}), "settings.width"),
        (serde_json::json!({"settings": {"height": 10_000_000}}), "settings.height"),
        (serde_json::json!({"settings": {"spp": 0}}), "settings.spp"),
        (serde_json::json!({"settings": {"dt_ps": -40.0}}), "settings.dt_ps"),
        (serde_json::json!({"settings": {"bins": 4_000_000_000u64}}), "settings.bins"),
        (serde_json::json!({"settings": {"widht": 10}}), "widht"),
        (serde_json::json!({"tile": 0}), "tile"),
        (
            serde_json::json!({"scene": {"camera": {"look_from": [0,0,1], "look_at": [0,0,1], "up": [0,1,0], "vfov_deg": 40}, "objects": []}}),
            "camera.look_at",
        ),
    ];
    for (body, field) in cases {
        rejected(&s, 422, field, || s.client(None).post_json("/v1/jobs", &body).expect("send"));
    }
}

#[test]
fn wrong_or_missing_token_is_401_and_healthz_is_open() {
    let s = TestServer::start("http-token", ServerConfig { token: Some("s3cret".into()), ..ServerConfig::default() });
    rejected(&s, 401, "token", || s.client(Some("wrong")).get("/v1/jobs").expect("send"));
    rejected(&s, 401, "token", || s.client(None).post_json("/v1/jobs", &JobSpec::default()).expect("send"));
    rejected(&s, 401, "token", || s.client(None).get("/metrics").expect("send"));
    assert_eq!(s.client(None).get("/healthz").expect("healthz").status, 200);
    assert_eq!(s.client(Some("s3cret")).get("/v1/jobs").expect("send").status, 200);
}

#[test]
fn unknown_job_is_404() {
    let s = TestServer::start("http-unknown", ServerConfig::default());
    rejected(&s, 404, "not found", || s.client(None).get("/v1/jobs/0123456789abcdef").expect("send"));
    rejected(&s, 404, "not found", || {
        s.client(None).put_bytes("/v1/jobs/0123456789abcdef/units/0", b"x").expect("send")
    });
}

#[test]
fn chunk_for_the_wrong_unit_tile_or_bins_is_422() {
    let s = TestServer::start("http-chunk", ServerConfig::default());
    let (job, spec) = s.small_job(None);
    let units = spec.validate().expect("valid").units();
    // Unit 9 (tile 0, second batch) uploaded as unit 0: its header names unit 9.
    let wrong_unit = chunk_for(&spec, &job, units[9], 20);
    rejected(&s, 422, "unit", || {
        s.client(None).put_bytes(&format!("/v1/jobs/{job}/units/0"), &wrong_unit).expect("send")
    });
    // Unit 0 claimed, but traced over another tile.
    let moved = Unit { tile: TileRect { x0: 16, ..units[0].tile }, ..units[0] };
    let wrong_tile = chunk_for(&spec, &job, moved, 20);
    rejected(&s, 422, "data window", || {
        s.client(None).put_bytes(&format!("/v1/jobs/{job}/units/0"), &wrong_tile).expect("send")
    });
    // Unit 0 with 30 bins where the job has 20.
    let wrong_bins = chunk_for(&spec, &job, units[0], 30);
    rejected(&s, 422, "bins", || {
        s.client(None).put_bytes(&format!("/v1/jobs/{job}/units/0"), &wrong_bins).expect("send")
    });
    // A unit index the job does not have.
    rejected(&s, 404, "unit 99", || {
        s.client(None).put_bytes(&format!("/v1/jobs/{job}/units/99"), &wrong_unit).expect("send")
    });
}

#[test]
fn truncated_or_non_exr_body_is_422() {
    let s = TestServer::start("http-truncated", ServerConfig::default());
    let (job, spec) = s.small_job(None);
    let unit = spec.validate().expect("valid").units()[0];
    let good = chunk_for(&spec, &job, unit, 20);
    rejected(&s, 422, "OpenEXR", || {
        s.client(None).put_bytes(&format!("/v1/jobs/{job}/units/0"), &good[..good.len() / 2]).expect("send")
    });
    rejected(&s, 422, "OpenEXR", || {
        s.client(None).put_bytes(&format!("/v1/jobs/{job}/units/0"), b"GIF89a not an exr").expect("send")
    });
    // The good chunk is then accepted, once.
    let a = s.client(None).put_bytes(&format!("/v1/jobs/{job}/units/0"), &good).expect("send");
    assert_eq!((a.status, error_text(&a)), (200, r#"{"status":"merged"}"#.to_string()));
    // Garbage for the now-merged unit is still an error, not a "duplicate".
    rejected(&s, 422, "OpenEXR", || {
        s.client(None).put_bytes(&format!("/v1/jobs/{job}/units/0"), b"garbage").expect("send")
    });
}

/// A body over the limit is refused with 413 from its Content-Length,
/// before any of it is read. (The request is written by hand and the body
/// never sent: a client still writing a large body when the server answers
/// and closes may see the connection reset instead of the answer.)
#[test]
fn oversized_body_is_413() {
    use std::io::{Read, Write};
    let s = TestServer::start("http-oversized", ServerConfig { max_body_bytes: 1 << 20, ..ServerConfig::default() });
    let (job, _) = s.small_job(None);
    let before = snapshot_dir(&s.data);
    let addr = s.base.trim_start_matches("http://");
    let mut stream = std::net::TcpStream::connect(addr).expect("connect");
    stream.set_read_timeout(Some(std::time::Duration::from_secs(10))).expect("timeout");
    write!(
        stream,
        "PUT /v1/jobs/{job}/units/0 HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/octet-stream\r\nContent-Length: {}\r\n\r\n",
        2 << 20
    )
    .expect("write");
    let mut answer = Vec::new();
    let mut buf = [0u8; 4096];
    while !answer.windows(4).any(|w| w == b"\r\n\r\n") {
        let n = stream.read(&mut buf).expect("read the answer");
        assert!(n > 0, "connection closed without an answer");
        answer.extend_from_slice(&buf[..n]);
    }
    let head = String::from_utf8_lossy(&answer);
    assert!(head.starts_with("HTTP/1.1 413"), "{head}");
    assert_eq!(snapshot_dir(&s.data), before);
}

#[test]
fn output_paths_cannot_leave_the_job() {
    let s = TestServer::start("http-traversal", ServerConfig::default());
    let (job, _) = s.small_job(None);
    // Not done yet: outputs are a conflict, whatever the path.
    rejected(&s, 409, "not done", || s.client(None).get(&format!("/v1/jobs/{job}/outputs/render.json")).expect("send"));
    rejected(&s, 404, "not found", || s.client(None).get("/v1/jobs/..%2F..%2Fetc/outputs").expect("send"));
}

/// The early preview: 409 before any unit is merged, then a PNG of the
/// whole frame in which the merged tile is lit and the others are black.
#[test]
fn preview_exists_after_the_first_merge() {
    let s = TestServer::start("http-preview", ServerConfig::default());
    let (job, spec) = s.small_job(None);
    rejected(&s, 409, "no merged unit", || s.client(None).get(&format!("/v1/jobs/{job}/preview.png")).expect("send"));
    // Tile 1 (top centre) sees the emitter, whose light is the only light
    // inside this job's 4 ns window.
    let unit = spec.validate().expect("valid").units()[1];
    let chunk = chunk_for(&spec, &job, unit, 20);
    assert_eq!(s.client(None).put_bytes(&format!("/v1/jobs/{job}/units/1"), &chunk).expect("send").status, 200);
    let a = s.client(None).get(&format!("/v1/jobs/{job}/preview.png")).expect("send");
    assert_eq!(a.status, 200);
    let image = image::load_from_memory(&a.body).expect("a PNG").to_rgb8();
    assert_eq!(image.dimensions(), (48, 36));
    let brightness = |x0: u32, y0: u32| -> u64 {
        (y0..y0 + 16)
            .flat_map(|y| (x0..x0 + 16).map(move |x| (x, y)))
            .map(|(x, y)| image.get_pixel(x, y).0.iter().map(|&v| v as u64).sum::<u64>())
            .sum()
    };
    // Tile 1 spans (16, 0) to (32, 16); tile 0, unmerged, (0, 0) to (16, 16).
    assert!(brightness(16, 0) > 0, "the merged tile is black");
    assert_eq!(brightness(0, 0), 0, "an unmerged tile is lit");
}

/// A heartbeat's body arriving after its headers (as a client that writes
/// them separately may send it) is read before the answer, so the
/// keep-alive connection stays usable for the next request. Found by the
/// load generator: with the body unread, hyper closed the connection and
/// ~0.04 % of the uploads that reused it failed with "peer disconnected".
#[test]
fn heartbeat_keeps_the_connection_alive_for_the_next_request() {
    use std::io::{Read, Write};
    let s = TestServer::start("http-keepalive", ServerConfig::default());
    let addr = s.base.trim_start_matches("http://");
    let mut stream = std::net::TcpStream::connect(addr).expect("connect");
    stream.set_read_timeout(Some(std::time::Duration::from_secs(10))).expect("timeout");
    let read_head = |stream: &mut std::net::TcpStream| {
        let mut answer = Vec::new();
        let mut buf = [0u8; 4096];
        while !answer.windows(4).any(|w| w == b"\r\n\r\n") {
            let n = stream.read(&mut buf).unwrap_or(0);
            if n == 0 {
                return None;
            }
            answer.extend_from_slice(&buf[..n]);
        }
        // Consume the (small) body too: our answers here carry Content-Length.
        let text = String::from_utf8_lossy(&answer).into_owned();
        let head_len = text.find("\r\n\r\n").expect("head") + 4;
        let len: usize = text
            .lines()
            .find_map(|l| l.to_ascii_lowercase().strip_prefix("content-length:").map(|v| v.trim().to_string()))
            .and_then(|v| v.parse().ok())
            .unwrap_or(0);
        let mut have = answer.len() - head_len;
        while have < len {
            let n = stream.read(&mut buf).unwrap_or(0);
            if n == 0 {
                return None;
            }
            have += n;
        }
        Some(text)
    };
    write!(
        stream,
        "POST /v1/leases/no-such-lease/heartbeat HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: 2\r\n\r\n"
    )
    .expect("write head");
    stream.flush().expect("flush");
    std::thread::sleep(std::time::Duration::from_millis(200));
    stream.write_all(b"{}").expect("write body");
    let first = read_head(&mut stream).expect("an answer to the heartbeat");
    assert!(first.starts_with("HTTP/1.1 404"), "{first}");
    write!(stream, "GET /healthz HTTP/1.1\r\nHost: {addr}\r\n\r\n").expect("second request");
    let second = read_head(&mut stream).expect("the connection was closed after the heartbeat");
    assert!(second.starts_with("HTTP/1.1 200"), "{second}");
}

/// Regression (seen once in `faults::killed_stalled_and_late_workers`):
/// a worker killed while its upload is being merged drops the connection, and
/// with it the handler waiting on the merge. The merge still completes; if it
/// was the job's last unit, the job must still be finalised, not stay
/// `rendering` at 100 % for ever. Here the only unit of a job is uploaded and
/// the client hangs up (write side shut, as a dying process's socket is)
/// while the large chunk (48 × 36 × 3000 bins; its upload takes ~0.7 s here)
/// is being merged. A hang-up that lands before the merge starts merges
/// nothing, and one after the answer tests nothing, so the hang-up is tried
/// at several delays until one lands mid-merge or the job is done.
#[test]
fn last_unit_merged_after_the_client_hung_up_still_finalises() {
    use std::io::Write;
    use std::time::{Duration, Instant};
    let s = TestServer::start("http-hangup", ServerConfig::default());
    let mut spec = JobSpec { tile: 64, batch_spp: Some(4), ..Default::default() };
    spec.settings.width = 48;
    spec.settings.height = 36;
    spec.settings.spp = 4;
    spec.settings.bins = 3000;
    spec.settings.dt_ps = 5.0;
    let job = s.submit(&spec, None);
    let unit = spec.validate().expect("valid").units()[0];
    let chunk = chunk_for(&spec, &job, unit, 3000);
    let addr = s.base.trim_start_matches("http://");
    let status = || -> serde_json::Value {
        serde_json::from_slice(&s.client(None).get(&format!("/v1/jobs/{job}")).expect("status").body).expect("json")
    };
    for delay_ms in [200, 50, 400, 100, 600, 0] {
        let mut stream = std::net::TcpStream::connect(addr).expect("connect");
        write!(
            stream,
            "PUT /v1/jobs/{job}/units/0 HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/octet-stream\r\n\
             Content-Length: {}\r\n\r\n",
            chunk.len()
        )
        .expect("write head");
        stream.write_all(&chunk).expect("write body");
        std::thread::sleep(Duration::from_millis(delay_ms));
        let _ = stream.shutdown(std::net::Shutdown::Both);
        drop(stream);
        let hung_up = Instant::now();
        loop {
            let st = status();
            if st["phase"] == "done" {
                return;
            }
            let waited = hung_up.elapsed();
            if st["units_done"] == 1 {
                // The failure this pins is a job that never finalises; the
                // deadline only bounds the wait. Finalising 3000 bins (EXRs,
                // frames, the movie) took over 20 s with the whole suite
                // running on 2 loaded cores, so the bound is generous.
                assert!(waited < Duration::from_secs(120), "all units merged but the job is not finalised: {st}");
            } else if waited > Duration::from_secs(3) {
                break; // hung up before the merge began: nothing merged, try a later hang-up
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }
    panic!("no hang-up delay led to a merge: {}", status());
}

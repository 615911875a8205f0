//! Helpers for the end-to-end tests: temp dirs, the binary, real coordinator and worker processes.

use lux_worker::client::Client;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub fn lux() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_lux"));
    c.env_remove("LUX_OUT").env_remove("LUX_TOKEN").env_remove("LUX_COORDINATOR").env("LUX_LOG", "warn");
    c
}

pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lux-cli-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// Every bin's linear EXR as f32 values, in bin order.
pub fn read_volume(out: &Path) -> Vec<Vec<f32>> {
    let mut files: Vec<PathBuf> =
        std::fs::read_dir(out.join("exr")).expect("exr dir").map(|e| e.expect("entry").path()).collect();
    files.sort();
    files
        .iter()
        .map(|p| {
            let image = exr::prelude::read_all_flat_layers_from_file(p).expect("readable EXR");
            let layer = &image.layer_data[0];
            layer.channel_data.list.iter().flat_map(|c| c.sample_data.values_as_f32().collect::<Vec<_>>()).collect()
        })
        .collect()
}

/// Asserts two movies agree to float-summation precision: the same sums
/// added in another order differ by a few f64 ulps, which can move the f32
/// output by one ulp (6e-8 relative); 1e-6 relative is the stated margin.
pub fn assert_same_movie(a: &[Vec<f32>], b: &[Vec<f32>]) {
    assert_eq!(a.len(), b.len(), "bin counts differ");
    let mut lit = 0;
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert_eq!(x.len(), y.len());
        for (i, (p, q)) in x.iter().zip(y).enumerate() {
            assert!((p - q).abs() <= 1e-6 * p.abs().max(q.abs()) + 1e-30, "bin {k} value {i}: {p} vs {q}");
            lit += (*p > 0.0) as usize;
        }
    }
    assert!(lit > 0, "both movies are black");
}

pub fn count_files(dir: &Path, ext: &str) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else { return 0 };
    entries
        .filter_map(|e| e.ok())
        .map(|e| {
            let p = e.path();
            if p.is_dir() {
                count_files(&p, ext)
            } else {
                (p.extension().and_then(|x| x.to_str()) == Some(ext)) as usize
            }
        })
        .sum()
}

/// A loopback port that was free a moment ago (for a coordinator that must
/// come back on the same address after a restart).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").expect("bind").local_addr().expect("addr").port()
}

/// A child process killed (SIGKILL) when dropped, so a failing test leaves nothing running.
pub struct Proc(pub Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Starts `lux serve` on `port` with `data`, and waits until /healthz answers.
pub fn start_coordinator(port: u16, data: &Path, extra: &[&str]) -> Proc {
    let mut child = lux()
        .args(["serve", "--listen", &format!("127.0.0.1:{port}"), "--data"])
        .arg(data)
        .args(extra)
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn coordinator");
    let stderr = child.stderr.take().expect("stderr");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if line.contains("listening on") {
                let _ = tx.send(());
            }
            eprintln!("[coordinator] {line}");
        }
    });
    rx.recv_timeout(Duration::from_secs(30)).expect("coordinator did not start");
    Proc(child)
}

pub fn start_worker(port: u16) -> Proc {
    Proc(
        lux()
            .args(["worker", "--coordinator", &format!("http://127.0.0.1:{port}"), "--threads", "1"])
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn worker"),
    )
}

pub fn client(port: u16) -> Client {
    Client::new(&format!("http://127.0.0.1:{port}"), None)
}

/// A job's status JSON, retrying while the coordinator is down.
pub fn status(port: u16, job: &str) -> serde_json::Value {
    let started = Instant::now();
    loop {
        if let Ok(a) = client(port).get(&format!("/v1/jobs/{job}")) {
            if a.status == 200 {
                return serde_json::from_slice(&a.body).expect("status json");
            }
        }
        assert!(started.elapsed() < Duration::from_secs(60), "no status for {job}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Waits until the job is done.
pub fn wait_done(port: u16, job: &str, timeout: Duration) {
    let started = Instant::now();
    loop {
        let s = status(port, job);
        match s["phase"].as_str() {
            Some("done") => return,
            Some("failed" | "cancelled") => panic!("job {job}: {s}"),
            _ => {}
        }
        assert!(started.elapsed() < timeout, "job {job} not done in {timeout:?}: {s}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

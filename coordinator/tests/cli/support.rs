//! Helpers for the end-to-end tests: temp dirs, the binary, real coordinator and worker processes.

use lux_api::Client;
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

/// A child's stderr lines, shared with the thread that reads them.
pub type StderrLines = std::sync::Arc<std::sync::Mutex<Vec<String>>>;

/// The lines `child` writes to its (piped) stderr, gathered as they come.
pub fn collect_stderr(child: &mut Child) -> StderrLines {
    let lines = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let stderr = child.stderr.take().expect("stderr");
    let sink = lines.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            sink.lock().expect("lock").push(line);
        }
    });
    lines
}

/// Waits until `lines` holds `count` lines containing `needle`; fails if
/// `child` exits first or after 60 s.
pub fn wait_for_lines(child: &mut Child, lines: &std::sync::Mutex<Vec<String>>, needle: &str, count: usize) {
    let started = Instant::now();
    while lines.lock().expect("lock").iter().filter(|l| l.contains(needle)).count() < count {
        if let Some(status) = child.try_wait().expect("wait") {
            panic!("exited ({status}) before {count} lines with {needle:?}: make the job bigger");
        }
        assert!(started.elapsed() < Duration::from_secs(60), "no {count} lines with {needle:?} in 60 s");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Waits (up to 10 s) for a line of `lines` starting with `prefix` to be
/// read, once the process that writes them has exited.
pub fn line_starting(lines: &std::sync::Mutex<Vec<String>>, prefix: &str) -> String {
    let started = Instant::now();
    loop {
        if let Some(line) = lines.lock().expect("lock").iter().find(|l| l.starts_with(prefix)) {
            return line.clone();
        }
        assert!(started.elapsed() < Duration::from_secs(10), "no line starting {prefix:?}: {:?}", lines.lock());
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Sends a real SIGINT (Ctrl-C) to the process `pid`.
pub fn sigint(pid: u32) {
    let kill = Command::new("kill").args(["-INT", &pid.to_string()]).status().expect("kill");
    assert!(kill.success());
}

/// The units an interrupted `lux render` says it kept, from its line
/// "interrupted: N of M units kept; …".
pub fn units_kept(line: &str) -> usize {
    let count = line.strip_prefix("interrupted: ").and_then(|rest| rest.split(' ').next());
    count.and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("not an interrupted line: {line}"))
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

/// A worker process with extra flags (`--name`, `--max-backoff-s`, …).
pub fn start_worker_with(port: u16, extra: &[&str]) -> Proc {
    Proc(
        lux()
            .args(["worker", "--coordinator", &format!("http://127.0.0.1:{port}"), "--threads", "1"])
            .args(extra)
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn worker"),
    )
}

/// SplitMix64: a seeded, repeatable stream for fault schedules.
#[derive(Debug, Clone)]
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `lo..hi` (hi > lo).
    pub fn range(&mut self, lo: u64, hi: u64) -> u64 {
        lo + self.next_u64() % (hi - lo)
    }
}

/// The unit lists of every accumulator of `job` under the data directory,
/// by (shard directory, tile file) name.
pub fn accumulator_units(data: &Path, job: &str) -> Vec<((String, String), Vec<u32>)> {
    let mut out = Vec::new();
    let acc = data.join("jobs").join(job).join("acc");
    let Ok(shards) = std::fs::read_dir(&acc) else { return out };
    for shard in shards.filter_map(|e| e.ok()) {
        for tile in std::fs::read_dir(shard.path()).expect("shard dir").filter_map(|e| e.ok()) {
            let name = tile.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') {
                continue;
            }
            let file = std::fs::File::open(tile.path()).expect("accumulator");
            let header = lux_coordinator::store::Accumulator::read_header(std::io::BufReader::new(file))
                .expect("readable accumulator header");
            out.push(((shard.file_name().to_string_lossy().into_owned(), name), header.units));
        }
    }
    out.sort();
    out
}

/// The uploads of `job` kept as they came and not yet folded into the
/// accumulators (`units/t<tile>/u<unit>.exr`), by tile, units ascending.
pub fn kept_units(data: &Path, job: &str) -> Vec<(u32, Vec<u32>)> {
    let mut out = Vec::new();
    let Ok(tiles) = std::fs::read_dir(data.join("jobs").join(job).join("units")) else { return out };
    for tile in tiles.filter_map(|e| e.ok()) {
        let t: u32 = tile.file_name().to_string_lossy().trim_start_matches('t').parse().expect("tile directory");
        let mut units: Vec<u32> = std::fs::read_dir(tile.path())
            .expect("tile dir")
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|n| !n.starts_with('.'))
            .map(|n| n.trim_start_matches('u').trim_end_matches(".exr").parse().expect("kept unit file"))
            .collect();
        units.sort_unstable();
        out.push((t, units));
    }
    out.sort();
    out
}

/// The units each shard holds, by shard directory name: its accumulators'
/// lists and every kept upload (which holds its unit for every shard). A
/// unit both kept and in an accumulator (a crash while folding) counts once,
/// as the store reads it. Before any fold there is no shard directory: the
/// kept units are then listed under "kept".
pub fn units_by_shard(data: &Path, job: &str) -> std::collections::BTreeMap<String, std::collections::BTreeSet<u32>> {
    let mut per_shard: std::collections::BTreeMap<String, std::collections::BTreeSet<u32>> = Default::default();
    for ((shard, _), list) in accumulator_units(data, job) {
        per_shard.entry(shard).or_default().extend(list);
    }
    let kept: Vec<u32> = kept_units(data, job).into_iter().flat_map(|(_, units)| units).collect();
    if per_shard.is_empty() && !kept.is_empty() {
        per_shard.insert("kept".into(), Default::default());
    }
    for units in per_shard.values_mut() {
        units.extend(&kept);
    }
    per_shard
}

/// Asserts every unit of the plan is in every shard exactly once: each
/// accumulator's list is strictly ascending (no unit twice), every
/// accumulator and kept upload holds only its own tile's units, and each
/// shard's lists with the kept uploads are together all `units` units.
pub fn assert_each_unit_merged_once(data: &Path, job: &str, units: u32, tiles: u32) {
    for ((shard, tile), list) in &accumulator_units(data, job) {
        assert!(list.windows(2).all(|w| w[0] < w[1]), "{shard}/{tile} lists a unit twice or out of order: {list:?}");
        let t: u32 = tile.trim_start_matches('t').trim_end_matches(".acc").parse().expect("tile number");
        assert!(list.iter().all(|u| u % tiles == t), "{shard}/{tile} holds another tile's unit: {list:?}");
    }
    for (t, list) in kept_units(data, job) {
        assert!(list.iter().all(|u| u % tiles == t), "units/t{t:06} keeps another tile's unit: {list:?}");
    }
    let per_shard = units_by_shard(data, job);
    assert!(!per_shard.is_empty(), "no accumulators or kept uploads for {job}");
    for (shard, all) in per_shard {
        assert_eq!(all.into_iter().collect::<Vec<_>>(), (0..units).collect::<Vec<_>>(), "shard {shard}: units missing");
    }
}

/// Temporary files (`.NAME.tmp-…`) left anywhere under `dir`.
pub fn temp_files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(dir) else { return out };
    for e in entries.filter_map(|e| e.ok()) {
        let p = e.path();
        if p.is_dir() {
            out.extend(temp_files(&p));
        } else if e.file_name().to_string_lossy().contains(".tmp-") {
            out.push(p);
        }
    }
    out
}

/// Waits for job `job` to be done, through `client`; panics if it fails, is cancelled or takes longer than `timeout`.
pub fn wait_http_done(client: &Client, job: &str, timeout: Duration) {
    let started = Instant::now();
    loop {
        let s = client.job(job).expect("status");
        match s.phase {
            lux_api::wire::Phase::Done => return,
            lux_api::wire::Phase::Failed | lux_api::wire::Phase::Cancelled => panic!("job {job}: {s:?}"),
            _ => {}
        }
        assert!(started.elapsed() < timeout, "job {job} not done in {timeout:?}: {s:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

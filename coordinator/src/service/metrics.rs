//! `GET /metrics`: jobs, units, leases and uploads in Prometheus' text format.

use super::AppState;
use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use lux_api::wire::Phase;
use std::fmt::Write as _;
use std::sync::atomic::Ordering;

pub(super) async fn metrics(State(state): State<AppState>) -> impl IntoResponse {
    let coordinator = &state.coordinator;
    let jobs = coordinator.entries();
    let mut by_phase = std::collections::BTreeMap::new();
    let (mut units_done, mut units_total) = (0usize, 0usize);
    for j in &jobs {
        *by_phase.entry(j.phase()).or_insert(0u64) += 1;
        let (d, t) = j.store.progress();
        units_done += d;
        units_total += t;
    }
    let (active, expired) = coordinator.lease_gauges();
    let c = coordinator.counters();
    let mut text = String::new();
    text.push_str("# HELP lux_jobs Jobs by phase.\n# TYPE lux_jobs gauge\n");
    for phase in Phase::ALL {
        let _ = writeln!(text, "lux_jobs{{phase=\"{phase}\"}} {}", by_phase.get(&phase).copied().unwrap_or(0));
    }
    let lines = [
        ("lux_units_done", "gauge", "Units merged, over all jobs.", units_done as u64),
        ("lux_units_total", "gauge", "Units planned, over all jobs.", units_total as u64),
        ("lux_leases_active", "gauge", "Leases held by workers.", active as u64),
        (
            "lux_leases_granted_total",
            "counter",
            "Leases granted since start.",
            c.leases_granted.load(Ordering::Relaxed),
        ),
        ("lux_leases_expired_total", "counter", "Leases that expired without a result.", expired),
        ("lux_chunk_bytes_total", "counter", "Bytes of chunk uploads received.", c.chunk_bytes.load(Ordering::Relaxed)),
        (
            "lux_disk_full_total",
            "counter",
            "Uploads refused because the data disk was full.",
            c.disk_full.load(Ordering::Relaxed),
        ),
        (
            "lux_units_quarantined_total",
            "counter",
            "Units taken out of circulation after repeated lost leases (their jobs failed).",
            c.units_quarantined.load(Ordering::Relaxed),
        ),
    ];
    for (name, kind, help, value) in lines {
        let _ = write!(text, "# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {value}\n");
    }
    text.push_str("# HELP lux_chunks_total Chunk uploads by result.\n# TYPE lux_chunks_total counter\n");
    for (result, v) in
        [("merged", &c.chunks_merged), ("duplicate", &c.chunks_duplicate), ("rejected", &c.chunks_rejected)]
    {
        let _ = writeln!(text, "lux_chunks_total{{result=\"{result}\"}} {}", v.load(Ordering::Relaxed));
    }
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], text)
}

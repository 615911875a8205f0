//! Unit tests of the benchmark on tiny frames.

use crate::*;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lux-bench-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

#[test]
fn first_arrival_interpolates_between_bin_centres() {
    // Peak 100: the 1 % threshold (1.0) is crossed halfway from bin 2 (0.5) to bin 3 (1.5).
    let curve = [0.0, 0.0, 0.5, 1.5, 100.0, 3.0];
    let t = first_arrival_ps(&curve, 0.0, 40.0).expect("lit");
    assert!((t - (2.5 * 40.0 + 20.0)).abs() < 1e-9, "{t}");
    assert_eq!(first_arrival_ps(&[0.0; 4], 0.0, 40.0), None);
    assert_eq!(first_arrival_ps(&[5.0, 1.0], 100.0, 10.0), Some(105.0));
}

#[test]
fn interpolation_is_linear_in_log_log() {
    let c = [(1.0, 1.0), (100.0, 0.01)];
    let e = interpolate(&c, 10.0).expect("inside");
    assert!((e - 0.1).abs() < 1e-12, "{e}");
    assert_eq!(interpolate(&c, 1000.0), None);
}

/// The whole bench on a tiny frame: the CSV has its columns and a row per
/// run, the reference is cached and reused, and NEE's error falls from 1
/// to 16 spp (by about 4× in expectation; the check asks for 2×).
#[test]
fn tiny_bench_writes_csv_and_error_falls() {
    let dir = temp_dir("tiny");
    let options = AccuracyOptions {
        width: 8,
        height: 6,
        max_spp: 16,
        reference_spp: 1024,
        samplers: vec![Sampler::Independent],
        dt_ps: vec![40.0, 80.0],
        sigma_ps: vec![25.0],
        budget_spp: 4,
        sweep_reference_spp: 64,
        cache: dir.join("cache"),
        out: dir.clone(),
        rounds: 2,
        ..AccuracyOptions::default()
    };
    let mut lines = Vec::new();
    let report = run_accuracy(&options, &mut |l| lines.push(l.to_string())).expect("bench");
    let text = std::fs::read_to_string(&report.csv).expect("csv");
    let mut rows = text.lines();
    assert_eq!(rows.next().expect("header"), CSV_COLUMNS.join(","));
    let rows: Vec<Vec<&str>> = rows.map(|l| l.split(',').collect()).collect();
    // 2 estimators × 5 spp + 2 dt + 1 σ.
    assert_eq!(rows.len(), 13);
    assert!(rows.iter().all(|r| r.len() == CSV_COLUMNS.len()));
    let col = |name: &str| CSV_COLUMNS.iter().position(|c| *c == name).expect("column");
    let nee_err = |spp: &str| -> f64 {
        let row = rows
            .iter()
            .find(|r| r[col("sweep")] == "spp" && r[col("estimator")] == "nee" && r[col("spp")] == spp)
            .expect("row");
        row[col("volume_rel_rmse")].parse().expect("number")
    };
    assert!(nee_err("16") < nee_err("1") / 2.0, "1 spp {} vs 16 spp {}", nee_err("1"), nee_err("16"));
    let dt80 = rows.iter().find(|r| r[col("sweep")] == "dt" && r[col("dt_ps")] == "80").expect("dt row");
    assert_eq!(dt80[col("bins")], "100");
    assert_eq!(dt80[col("histogram_bytes")], (8 * 6 * 100 * 3 * 8).to_string());
    assert!(
        report.comparisons.iter().any(|c| c.metric == Metric::Volume && c.clock == Clock::Wall && !c.points.is_empty())
    );
    let md = markdown(&report);
    assert!(md.contains("| nee | independent | 16 |"));
    let header = md.lines().find(|l| l.starts_with("| estimator")).expect("table");
    let row = md.lines().find(|l| l.starts_with("| nee | independent | 16 |")).expect("row");
    assert_eq!(header.matches('|').count(), row.matches('|').count(), "{header}\n{row}");

    // A second run reuses every reference and gets the same errors.
    let mut again = Vec::new();
    let second = run_accuracy(&options, &mut |l| again.push(l.to_string())).expect("bench");
    assert!(again.iter().filter(|l| l.starts_with("reference")).all(|l| l.contains("cached")), "{again:?}");
    for (a, b) in report.runs.iter().zip(&second.runs) {
        assert_eq!(a.volume_rel_rmse, b.volume_rel_rmse);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_options_are_named() {
    let check = |o: AccuracyOptions| o.check().expect_err("bad").to_string();
    assert!(check(AccuracyOptions { max_spp: 100, ..Default::default() }).contains("--max-spp"));
    assert!(check(AccuracyOptions { reference_spp: 1024, ..Default::default() }).contains("--reference-spp"));
    assert!(check(AccuracyOptions { dt_ps: vec![33.0], ..Default::default() }).contains("--dt-ps 33"));
    assert!(check(AccuracyOptions { samplers: vec![], ..Default::default() }).contains("--samplers"));
}

/// Different settings never share a reference.
#[test]
fn reference_keys_follow_settings() {
    let job = |f: &dyn Fn(&mut RenderSettingsSpec)| {
        let mut s = RenderSettingsSpec::default();
        f(&mut s);
        reference_key(&JobSpec { settings: s, ..JobSpec::default() })
    };
    let base = job(&|_| {});
    assert_eq!(base, job(&|_| {}));
    assert_ne!(base, job(&|s| s.dt_ps = 20.0));
    assert_ne!(base, job(&|s| s.sigma_ps = 25.0));
    assert_ne!(base, job(&|s| s.spp = 512));
    assert_ne!(base, job(&|s| s.seed = 9));
    assert_ne!(base, job(&|s| s.width = 65));
}

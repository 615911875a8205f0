//! What the container deployment relies on: `lux health` as the health check,
//! and the token read from a secret file (`--token-file`) by serve, client and worker.

use crate::support::{free_port, lux, start_coordinator, temp_dir};

#[test]
fn health_exits_zero_only_when_the_coordinator_answers() {
    let port = free_port();
    let url = format!("http://127.0.0.1:{port}");
    let down = lux().args(["health", "--coordinator", &url]).output().expect("run lux health");
    assert!(!down.status.success(), "health succeeded with no coordinator");
    assert!(String::from_utf8_lossy(&down.stderr).contains("healthz"), "{}", String::from_utf8_lossy(&down.stderr));

    let dir = temp_dir("deploy-health");
    let _coordinator = start_coordinator(port, &dir.join("data"), &["--token", "t0ken"]);
    // /healthz is the one route that needs no token, so a probe works without the secret.
    let up = lux().args(["health", "--coordinator", &url]).output().expect("run lux health");
    assert!(up.status.success(), "{}", String::from_utf8_lossy(&up.stderr));
}

#[test]
fn token_file_is_used_by_serve_and_by_clients() {
    let dir = temp_dir("deploy-token-file");
    let token = dir.join("token");
    std::fs::write(&token, "from-a-secret\n").expect("write token");
    let port = free_port();
    let url = format!("http://127.0.0.1:{port}");
    let _coordinator = start_coordinator(port, &dir.join("data"), &["--token-file", token.to_str().expect("utf8")]);

    let submit = |extra: &[&str]| {
        lux()
            .args(["submit", "--width", "8", "--height", "6", "--spp", "1", "--bins", "8", "--coordinator", &url])
            .args(extra)
            .output()
            .expect("run lux submit")
    };
    let without = submit(&[]);
    assert!(!without.status.success());
    assert!(String::from_utf8_lossy(&without.stderr).contains("401"), "{}", String::from_utf8_lossy(&without.stderr));
    let wrong = submit(&["--token", "from-a-secret-but-longer"]);
    assert!(!wrong.status.success(), "a wrong token was accepted");
    let with_file = submit(&["--token-file", token.to_str().expect("utf8")]);
    assert!(with_file.status.success(), "{}", String::from_utf8_lossy(&with_file.stderr));
    assert_eq!(String::from_utf8_lossy(&with_file.stdout).trim().len(), 16, "a job id");
}

#[test]
fn serve_refuses_an_empty_or_missing_token_file() {
    let dir = temp_dir("deploy-bad-token-file");
    let empty = dir.join("empty");
    std::fs::write(&empty, "\n").expect("write");
    for (file, says) in [(empty.clone(), "is empty"), (dir.join("missing"), "missing")] {
        let out = lux()
            .args(["serve", "--listen", "0.0.0.0:0", "--data"])
            .arg(dir.join("data"))
            .arg("--token-file")
            .arg(&file)
            .output()
            .expect("run lux serve");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "serve started with {}", file.display());
        assert!(stderr.contains(says), "{stderr}");
    }
    assert!(!dir.join("data").exists(), "a refused start created the data directory");
}

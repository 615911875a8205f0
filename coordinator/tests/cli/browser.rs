//! The dashboard in a real browser: headless Chromium driven over WebDriver
//! (chromedriver) during a real render by `lux serve` and `lux worker`.
//!
//! Skipped (it says so and passes) when `chromedriver` is not installed,
//! unless `LUX_REQUIRE_BROWSER=1` (CI sets it). `LUX_DASHBOARD_SCREENSHOT=path`
//! saves a 1280 × 800 screenshot of the job page mid-render.
//!
//! The WebDriver client is the few W3C commands this test needs, over ureq
//! (already a dev-dependency): a crate such as fantoccini would bring a
//! second HTTP stack for six endpoints.

use crate::support::{Proc, free_port, start_coordinator, start_worker_with, temp_dir};
use lux_common::job::JobSpec;
use serde_json::{Value, json};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const TOKEN: &str = "browser-test-token";
/// How long the browser may take to show each thing the test waits for
/// (generous: the machine running CI may be busy).
const WAIT: Duration = Duration::from_secs(30);

/// A WebDriver session.
struct Browser {
    agent: ureq::Agent,
    session: String,
    base: String,
    _driver: Proc,
}

/// What the page shows, for a failure message.
const DIAGNOSIS: &str = "const i = document.getElementById('bin-image'), s = document.getElementById('scrubber');
  return JSON.stringify({ url: location.href, error: (document.getElementById('error') || {}).textContent,
    image: i && [i.dataset.bin, i.src, i.complete, i.naturalWidth], scrubber: s && [s.value, s.max] });";

/// The W3C key of an element reference.
const ELEMENT: &str = "element-6066-11e4-a52e-4f735466cecf";

impl Browser {
    fn start() -> Option<Browser> {
        let port = free_port();
        let driver = Command::new("chromedriver")
            .arg(format!("--port={port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn();
        let driver = match driver {
            Ok(child) => Proc(child),
            Err(e) => {
                assert!(
                    std::env::var("LUX_REQUIRE_BROWSER").as_deref() != Ok("1"),
                    "LUX_REQUIRE_BROWSER=1 but chromedriver does not start: {e}"
                );
                eprintln!("skipped: chromedriver is not installed ({e}); set LUX_REQUIRE_BROWSER=1 to fail instead");
                return None;
            }
        };
        let agent: ureq::Agent = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_global(Some(Duration::from_secs(60)))
            .build()
            .new_agent();
        let base = format!("http://127.0.0.1:{port}");
        let started = Instant::now();
        while agent.get(&format!("{base}/status")).call().is_err() {
            assert!(started.elapsed() < WAIT, "chromedriver did not answer on {base}");
            std::thread::sleep(Duration::from_millis(50));
        }
        // Headless Chromium as root in a container needs these.
        let args = [
            "--headless=new",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--window-size=1280,800",
            "--hide-scrollbars",
        ];
        let caps = json!({ "capabilities": { "alwaysMatch": {
            "browserName": "chrome",
            "goog:chromeOptions": { "args": args }
        }}});
        let mut b = Browser { agent, session: String::new(), base, _driver: driver };
        let answer = b.call("POST", "/session", caps);
        b.session = answer["sessionId"].as_str().unwrap_or_else(|| panic!("no session: {answer}")).to_string();
        Some(b)
    }

    /// One WebDriver command; its `value`.
    fn call(&self, method: &str, path: &str, body: Value) -> Value {
        let url = if path == "/session" {
            format!("{}{path}", self.base)
        } else {
            format!("{}/session/{}{path}", self.base, self.session)
        };
        let resp = match method {
            "GET" => self.agent.get(&url).call(),
            "DELETE" => self.agent.delete(&url).call(),
            _ => self.agent.post(&url).send_json(&body),
        };
        let mut resp = resp.unwrap_or_else(|e| panic!("WebDriver {method} {path}: {e}"));
        let ok = resp.status().is_success();
        let v: Value = resp.body_mut().read_json().expect("WebDriver JSON");
        assert!(ok, "WebDriver {method} {path}: {v}");
        v["value"].clone()
    }

    fn goto(&self, url: &str) {
        self.call("POST", "/url", json!({ "url": url }));
    }

    fn find(&self, css: &str) -> String {
        let v = self.call("POST", "/element", json!({ "using": "css selector", "value": css }));
        v[ELEMENT].as_str().expect("an element").to_string()
    }

    fn click(&self, css: &str) {
        let el = self.find(css);
        self.call("POST", &format!("/element/{el}/click"), json!({}));
    }

    fn type_into(&self, css: &str, text: &str) {
        let el = self.find(css);
        self.call("POST", &format!("/element/{el}/value"), json!({ "text": text }));
    }

    /// Runs `script` (a function body) in the page; what it returns.
    fn js(&self, script: &str) -> Value {
        self.call("POST", "/execute/sync", json!({ "script": script, "args": [] }))
    }

    /// Waits for `script` to return something other than null or false.
    fn wait_for(&self, what: &str, script: &str) -> Value {
        let started = Instant::now();
        loop {
            let v = self.js(script);
            if !(v.is_null() || v == Value::Bool(false)) {
                return v;
            }
            if started.elapsed() > WAIT {
                let state = self.js(DIAGNOSIS);
                panic!("the page never showed {what}; the page: {state}");
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn screenshot_png(&self) -> Vec<u8> {
        base64_decode(self.call("GET", "/screenshot", Value::Null).as_str().expect("base64"))
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        if !self.session.is_empty() {
            let _ = self.agent.delete(&format!("{}/session/{}", self.base, self.session)).call();
        }
    }
}

fn base64_decode(text: &str) -> Vec<u8> {
    let value = |c: u8| match c {
        b'A'..=b'Z' => c - b'A',
        b'a'..=b'z' => c - b'a' + 26,
        b'0'..=b'9' => c - b'0' + 52,
        b'+' => 62,
        _ => 63,
    };
    let clean: Vec<u8> = text.bytes().filter(|c| !matches!(c, b'=' | b'\n' | b'\r')).map(value).collect();
    let mut out = Vec::with_capacity(clean.len() * 3 / 4);
    for chunk in clean.chunks(4) {
        let n = chunk.iter().enumerate().fold(0u32, |acc, (i, &v)| acc | (v as u32) << (18 - 6 * i));
        out.extend_from_slice(&n.to_be_bytes()[1..chunk.len()]);
    }
    out
}

/// A job that takes a single-threaded worker minutes (the test cancels it):
/// 48 tiles × 64 batches of 16 spp, each unit tens of milliseconds.
fn slow_job() -> JobSpec {
    let mut spec = JobSpec { tile: 32, batch_spp: Some(16), ..Default::default() };
    spec.settings.width = 256;
    spec.settings.height = 192;
    spec.settings.spp = 1024;
    spec.settings.bins = 80;
    spec.settings.dt_ps = 100.0;
    spec
}

/// Log in through the form, see the job listed and its progress advance,
/// move the job page's scrubber to a lit bin and find its image not black,
/// cancel the job from the page.
#[test]
fn dashboard_in_a_real_browser_during_a_render() {
    let Some(browser) = Browser::start() else { return };
    let port = free_port();
    let dir = temp_dir("browser");
    let _coordinator = start_coordinator(port, &dir.join("data"), &["--token", TOKEN]);
    let client = lux_api::Client::new(&format!("http://127.0.0.1:{port}"), Some(TOKEN.into()));
    let job = client.submit(&slow_job()).expect("submit").id;
    let _worker = start_worker_with(port, &["--token", TOKEN, "--name", "browser-worker"]);
    let site = format!("http://127.0.0.1:{port}");

    // No session: the page sends the browser to the login form.
    browser.goto(&format!("{site}/"));
    browser.wait_for("the login form", "return location.pathname === '/login' && !!document.getElementById('token')");
    browser.type_into("#token", TOKEN);
    browser.click("#login");
    browser.wait_for("the job list", "return location.pathname === '/' && !!document.querySelector('#jobs tbody')");

    let units = format!("(r => r && +r.dataset.units)(document.querySelector('#jobs tr[data-job=\"{job}\"]'))");
    let first =
        browser.wait_for("the job listed with a merged unit", &format!("return {units}")).as_u64().expect("units");
    browser.wait_for("the progress advancing", &format!("return {units} > {first}"));

    browser.goto(&format!("{site}/jobs/{job}"));
    let energy: lux_api::wire::LiveEnergy =
        client.get(&format!("/v1/jobs/{job}/energy")).expect("energy").json().expect("json");
    let lit = energy.brightest_bin.expect("a merged unit has light");
    // Away from the lit bin first, then the scrubber is moved to it as a user drags it.
    let other = (lit + energy.energy.len() as u32 / 2) % energy.energy.len() as u32;
    browser.wait_for("the scrubber", "return +document.getElementById('scrubber').max > 0");
    for bin in [other, lit] {
        browser.js(&format!(
            "const s = document.getElementById('scrubber'); s.value = '{bin}'; s.dispatchEvent(new Event('input')); return 0;"
        ));
    }
    browser.wait_for(
        "the lit bin's image",
        &format!("const i = document.getElementById('bin-image'); return i.dataset.bin === '{lit}' && i.complete && i.naturalWidth > 0"),
    );
    let lit_pixels =
        browser.js("const i = document.getElementById('bin-image'); const c = document.createElement('canvas');
         c.width = i.naturalWidth; c.height = i.naturalHeight; const g = c.getContext('2d'); g.drawImage(i, 0, 0);
         const d = g.getImageData(0, 0, c.width, c.height).data; let n = 0;
         for (let k = 0; k < d.length; k += 4) if (d[k] + d[k + 1] + d[k + 2] > 0) n++; return n;");
    assert!(lit_pixels.as_u64().unwrap_or(0) > 0, "the lit bin {lit}'s image is black: {lit_pixels}");

    if let Ok(path) = std::env::var("LUX_DASHBOARD_SCREENSHOT") {
        // Every tile has a batch (48 tiles), and the wavefront is a few bins past the direct light.
        let units = client.job(&job).expect("status").units_total / 64;
        browser.wait_for("every tile merged", &format!("return document.getElementById('progress-text').textContent.includes('units') && job.version >= {units} + 12"));
        let later = (lit + 2).min(energy.energy.len() as u32 - 1);
        browser.js(&format!(
            "const s = document.getElementById('scrubber'); s.value = '{later}'; s.dispatchEvent(new Event('input')); return 0;"
        ));
        browser.wait_for(
            "the steady preview",
            "return document.getElementById('steady').complete && document.getElementById('steady').naturalWidth > 0",
        );
        std::thread::sleep(Duration::from_millis(3500));
        std::fs::write(&path, browser.screenshot_png()).expect("write the screenshot");
        eprintln!("screenshot of the job page in {path}");
    }

    // The priority, changed from the page, reaches the coordinator.
    browser.js("const p = document.getElementById('priority'); p.focus(); p.value = '7'; return 0;");
    browser.click("#set-priority");
    let started = Instant::now();
    while client.job(&job).expect("status").priority != 7 {
        assert!(started.elapsed() < Duration::from_secs(30), "the page's priority never reached the coordinator");
        std::thread::sleep(Duration::from_millis(100));
    }
    // A fresh page shows the priority the coordinator now holds (the test typed it into the old one).
    browser.goto(&format!("{site}/jobs/{job}"));
    browser
        .wait_for("the reloaded page showing priority 7", "return document.getElementById('priority').value === '7'");

    browser.wait_for("the cancel button", "return !document.getElementById('cancel').hidden");
    browser.click("#cancel");
    browser.wait_for("the phase cancelled", "return document.getElementById('phase').textContent === 'cancelled'");
    assert_eq!(client.job(&job).expect("status").phase, lux_api::wire::Phase::Cancelled);
}

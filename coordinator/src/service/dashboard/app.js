// Lux Aurumque dashboard: polls the /v1 API with the session cookie and
// draws what it answers. State-changing requests carry the session's CSRF
// token (from the page's <meta> tag) in X-CSRF-Token.
"use strict";

const CSRF = document.querySelector('meta[name="csrf-token"]')?.content || "";
const POLL_MS = 1000;
// A steady preview reads every accumulator of the job; above this many
// voxels it is refreshed only on request.
const STEADY_AUTO_VOXELS = 64e6;
const BIN_REFRESH_MS = 3000;
const $ = (id) => document.getElementById(id);

async function api(path, method = "GET", body = undefined) {
  const headers = {};
  if (method !== "GET") headers["X-CSRF-Token"] = CSRF;
  if (body !== undefined) headers["Content-Type"] = "application/json";
  const r = await fetch(path, { method, headers, credentials: "same-origin", body: body === undefined ? undefined : JSON.stringify(body) });
  if (r.status === 401) { location.href = "/login"; throw new Error("not logged in"); }
  if (!r.ok) {
    let msg = r.status + " " + r.statusText;
    try { msg = (await r.json()).error || msg; } catch (_) { /* not JSON */ }
    throw new Error(msg);
  }
  return r.json();
}

function showError(e) {
  const el = $("error");
  if (!el) return;
  el.hidden = !e;
  el.textContent = e ? String(e.message || e) : "";
}

function el(tag, attrs = {}, ...children) {
  const node = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs)) {
    if (k === "class") node.className = v; else if (k === "text") node.textContent = v; else node.setAttribute(k, v);
  }
  for (const c of children) node.append(c);
  return node;
}

function duration(s) {
  if (s == null || !isFinite(s)) return "—";
  s = Math.round(s);
  if (s < 60) return s + " s";
  if (s < 3600) return Math.floor(s / 60) + " min " + (s % 60) + " s";
  return Math.floor(s / 3600) + " h " + Math.floor((s % 3600) / 60) + " min";
}

function phaseBadge(phase) { return el("span", { class: "phase " + phase, text: phase }); }

function bar(fraction) {
  const fill = el("div");
  fill.style.width = (100 * Math.min(1, Math.max(0, fraction))).toFixed(1) + "%";
  return el("div", { class: "bar" }, fill);
}

function stamp() { const u = $("updated"); if (u) u.textContent = "updated " + new Date().toLocaleTimeString(); }

function setupLogout() {
  const b = $("logout");
  if (!b || document.body.dataset.login !== "1") return;
  b.hidden = false;
  b.onclick = async () => {
    await fetch("/logout", { method: "POST", headers: { "X-CSRF-Token": CSRF }, credentials: "same-origin" });
    location.href = "/login";
  };
}

function leasesByJob(workers) {
  const count = {};
  for (const w of workers) for (const l of w.leases) count[l.job] = (count[l.job] || 0) + 1;
  return count;
}

// ---- the job list and the workers ----

async function refreshIndex() {
  try {
    const [jobs, workers] = await Promise.all([api("/v1/jobs"), api("/v1/workers")]);
    const onJob = leasesByJob(workers);
    const body = $("jobs").querySelector("tbody");
    body.replaceChildren(...jobs.map((j) => {
      const link = el("a", { href: "/jobs/" + encodeURIComponent(j.id) }, el("code", { text: j.id.slice(0, 12) }));
      const progress = el("td", {}, bar(j.progress), el("span", { class: "muted", text: " " + (100 * j.progress).toFixed(1) + "% · " + j.units_done + "/" + j.units_total + " units" }));
      const eta = j.phase === "rendering" ? duration(j.eta_seconds) : "—";
      const row = el("tr", { "data-job": j.id, "data-units": String(j.units_done) },
        el("td", {}, link), el("td", { class: "phase-cell" }, phaseBadge(j.phase)), progress,
        el("td", { class: "spp", text: j.spp_done + " / " + j.spp_total + " spp" }), el("td", { text: eta }),
        el("td", { text: String(onJob[j.id] || 0) + (j.blocked_workers.length ? " (" + j.blocked_workers.length + " blocked)" : "") }),
        el("td", { text: String(j.priority) }), el("td", { class: "muted", text: new Date(j.created_unix_ms).toLocaleString() }));
      return row;
    }));
    $("no-jobs").hidden = jobs.length > 0;
    const wbody = $("workers").querySelector("tbody");
    wbody.replaceChildren(...workers.map((w) => {
      const age = w.leases.length ? Math.max(...w.leases.map((l) => l.heartbeat_age_s)) : null;
      const leases = w.leases.map((l) => l.job.slice(0, 8) + " · " + l.unit).join(", ") || "—";
      const blocked = w.blocked.map((b) => b.job.slice(0, 8) + ": " + b.reason + " (" + b.failures + "×)").join("; ") || "—";
      return el("tr", { "data-worker": w.worker }, el("td", { text: w.worker }), el("td", { text: leases }),
        el("td", { text: age == null ? "—" : age.toFixed(1) + " s" }), el("td", { class: w.blocked.length ? "error" : "", text: blocked }));
    }));
    $("no-workers").hidden = workers.length > 0;
    showError(null);
    stamp();
  } catch (e) { showError(e); }
}

// ---- one job's page ----

const job = { id: document.body.dataset.job, status: null, bins: 0, dtPs: 0, t0Ps: 0, energy: [], bin: null, chosen: false,
  version: -1, lastBinLoad: 0, loading: false, pending: false, playing: null, voxels: 0, steadyVersion: -1, outputsShown: false };

function binUrl(bin) {
  return "/v1/jobs/" + encodeURIComponent(job.id) + "/preview.png?bin=" + bin + "&v=" + job.version;
}

// Loads one bin's PNG at a time: while one loads, only the latest request waits.
function loadBin() {
  if (job.bin == null || job.version <= 0) return;
  if (job.loading) { job.pending = true; return; }
  job.loading = true;
  job.lastBinLoad = Date.now();
  const bin = job.bin;
  const img = new Image();
  const done = () => { job.loading = false; if (job.pending) { job.pending = false; loadBin(); } };
  // The loaded image takes the shown one's place, so nothing is fetched twice.
  img.onload = () => {
    img.id = "bin-image"; img.alt = "time bin " + bin; img.dataset.bin = String(bin);
    $("bin-image").replaceWith(img); $("bin-empty").hidden = true; done();
  };
  img.onerror = () => done();
  img.src = binUrl(bin);
}

function setBin(bin, user) {
  bin = Math.max(0, Math.min(job.bins - 1, bin | 0));
  if (user) job.chosen = true;
  job.bin = bin;
  $("scrubber").value = String(bin);
  const t = job.t0Ps + (bin + 0.5) * job.dtPs;
  $("bin-label").textContent = "bin " + bin + " · " + (t >= 1000 ? (t / 1000).toFixed(2) + " ns" : t.toFixed(0) + " ps");
  drawEnergy();
  loadBin();
}

function drawEnergy() {
  const svg = $("energy");
  const e = job.energy;
  if (!e.length) return;
  const max = Math.max(...e, 1e-300);
  const pts = e.map((v, i) => (e.length === 1 ? 500 : (1000 * i) / (e.length - 1)).toFixed(1) + "," + (195 - (190 * v) / max).toFixed(1)).join(" ");
  const x = job.bin == null ? -10 : e.length === 1 ? 500 : (1000 * job.bin) / (e.length - 1);
  svg.innerHTML = '<polyline points="' + pts + '"/><line x1="' + x + '" x2="' + x + '" y1="0" y2="200"/>';
  const end = job.t0Ps + job.bins * job.dtPs;
  $("energy-axis").innerHTML = "<span>" + (job.t0Ps / 1000).toFixed(2) + " ns</span><span>" + (end / 1000).toFixed(2) + " ns</span>";
}

async function refreshEnergy() {
  const e = await api("/v1/jobs/" + encodeURIComponent(job.id) + "/energy");
  job.energy = e.energy; job.bins = e.energy.length; job.dtPs = e.dt_ps; job.t0Ps = e.t0_ps;
  $("scrubber").max = String(Math.max(0, job.bins - 1));
  if (!job.chosen && e.brightest_bin != null) setBin(e.brightest_bin, false);
  // A new merge refreshes the shown bin at most every few seconds (each is a shard read).
  else if (job.bin != null) { drawEnergy(); if (Date.now() - job.lastBinLoad > BIN_REFRESH_MS) loadBin(); }
  else drawEnergy();
}

function refreshSteady(force) {
  if (job.version <= 0) return;
  const big = job.voxels > STEADY_AUTO_VOXELS;
  $("steady-refresh").hidden = !big || job.status.phase === "done";
  if (job.status.phase === "done") return;
  if (!force && (big || job.steadyVersion === job.version)) return;
  job.steadyVersion = job.version;
  const img = new Image();
  const want = "/v1/jobs/" + encodeURIComponent(job.id) + "/preview.png?v=" + job.version;
  img.onload = () => { $("steady").src = want; $("steady-empty").hidden = true; };
  img.src = want;
}

async function showOutputs() {
  if (job.outputsShown) return;
  job.outputsShown = true;
  const base = "/v1/jobs/" + encodeURIComponent(job.id) + "/outputs/";
  const list = await api(base.slice(0, -1));
  const files = list.files;
  const url = (f) => base + f.split("/").map(encodeURIComponent).join("/");
  $("outputs").replaceChildren(...files.map((f) => el("li", {}, el("a", { href: url(f), text: f }))));
  const steady = files.find((f) => /steady.*\.png$/.test(f));
  if (steady) { $("steady").src = url(steady); $("steady-empty").hidden = true; }
  // The movie: an H.264 MP4 plays in <video>, an animated PNG in <img>.
  const mp4 = files.find((f) => f.endsWith(".mp4"));
  const apng = files.find((f) => f.endsWith(".apng"));
  if (mp4 || apng) {
    $("movie-box").hidden = false;
    $("movie").replaceChildren(mp4 ? el("video", { src: url(mp4), controls: "", autoplay: "", loop: "", muted: "", playsinline: "" })
      : el("img", { src: url(apng), alt: "movie" }));
  }
}

function updateButtons(s) {
  $("cancel").hidden = !(s.phase === "rendering" || s.phase === "paused");
  $("restart").hidden = !(s.phase === "cancelled" || s.phase === "failed");
}

async function refreshJob() {
  // A slow poll (a large job's energy) is not overtaken by the next one.
  if (job.refreshing) return;
  job.refreshing = true;
  try {
    const [s, workers] = await Promise.all([api("/v1/jobs/" + encodeURIComponent(job.id)), api("/v1/workers")]);
    job.status = s;
    const phase = $("phase");
    phase.className = "phase " + s.phase; phase.textContent = s.phase;
    $("bar-fill").style.width = (100 * s.progress).toFixed(1) + "%";
    $("progress-text").textContent = (100 * s.progress).toFixed(1) + "% · " + s.units_done + "/" + s.units_total + " units · " + s.spp_done + "/" + s.spp_total + " spp";
    $("eta").textContent = s.phase === "rendering" ? "ETA " + duration(s.eta_seconds) : "";
    const err = s.error || s.paused_reason;
    $("job-error").hidden = !err; $("job-error").textContent = err || "";
    updateButtons(s);
    // Not while someone is typing a new one.
    if (document.activeElement !== $("priority")) $("priority").value = String(s.priority);
    const mine = [];
    for (const w of workers) for (const l of w.leases) if (l.job === job.id) mine.push(w.worker + " · unit " + l.unit + " · heartbeat " + l.heartbeat_age_s.toFixed(1) + " s ago");
    for (const b of s.blocked_workers) mine.push(b.worker + " — blocked: " + b.reason);
    $("job-workers").replaceChildren(...(mine.length ? mine : ["none"]).map((t) => el("li", { text: t })));
    if (s.units_done !== job.version) {
      if (s.units_done > 0) await refreshEnergy();
      refreshSteady(false);
      // Only once the curve is in: a failed fetch is tried again on the next poll.
      job.version = s.units_done;
    }
    if (s.phase === "done") await showOutputs();
    showError(null);
    stamp();
  } catch (e) { showError(e); } finally { job.refreshing = false; }
}

async function action(kind, method, path, body = undefined) {
  if (kind === "delete" && !confirm("Delete this job and free its store?")) return;
  try {
    await api("/v1/jobs/" + encodeURIComponent(job.id) + path, method, body);
    if (kind === "delete") { location.href = "/"; return; }
    job.outputsShown = false;
    await refreshJob();
  } catch (e) { showError(e); }
}

function setupJob() {
  $("scrubber").addEventListener("input", (ev) => setBin(+ev.target.value, true));
  $("energy").addEventListener("click", (ev) => {
    const r = ev.currentTarget.getBoundingClientRect();
    if (job.bins) setBin(Math.round(((ev.clientX - r.left) / r.width) * (job.bins - 1)), true);
  });
  $("cancel").onclick = () => action("cancel", "POST", "/cancel");
  $("restart").onclick = () => action("restart", "POST", "/restart");
  $("delete").onclick = () => action("delete", "DELETE", "");
  $("set-priority").onclick = () => {
    const priority = Number($("priority").value);
    if (!Number.isInteger(priority)) { showError(new Error("priority must be a whole number")); return; }
    $("priority").blur();
    action("priority", "POST", "/priority", { priority });
  };
  $("steady-refresh").onclick = () => refreshSteady(true);
  $("play").onclick = () => {
    if (job.playing) { clearInterval(job.playing); job.playing = null; $("play").textContent = "▶"; return; }
    $("play").textContent = "❚❚";
    job.playing = setInterval(() => { if (!job.loading && job.bins) setBin(((job.bin ?? -1) + 1) % job.bins, true); }, 80);
  };
  api("/v1/jobs/" + encodeURIComponent(job.id) + "/spec").then((spec) => {
    const st = spec.settings || {};
    job.voxels = (st.width || 0) * (st.height || 0) * (st.bins || 0);
  }).catch(() => {});
  refreshJob();
  setInterval(refreshJob, POLL_MS);
}

setupLogout();
if (document.body.dataset.page === "index") { refreshIndex(); setInterval(refreshIndex, POLL_MS); }
if (document.body.dataset.page === "job") setupJob();

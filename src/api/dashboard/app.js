// graspdb dashboard: plain JavaScript, no build step. Every API call carries the token
// from the login field (kept in localStorage) or ?token= in the address.
"use strict";

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);
if (params.get("token")) {
  localStorage.setItem("graspdb-token", params.get("token"));
}
let token = localStorage.getItem("graspdb-token") || "";
let cursor = null;
let timers = [];

function showError(message) {
  const e = $("error");
  e.textContent = message || "";
  e.hidden = !message;
}

async function api(path, options = {}) {
  const headers = Object.assign({ Authorization: "Bearer " + token }, options.headers || {});
  if (options.body && typeof options.body !== "string") {
    options.body = JSON.stringify(options.body);
    headers["Content-Type"] = "application/json";
  }
  const r = await fetch("/api/v1" + path, Object.assign({}, options, { headers }));
  if (r.status === 401) {
    setLoggedIn(false);
    throw new Error("log in with the appliance's access token");
  }
  if (!r.ok) {
    let message = r.status + " " + r.statusText;
    try { message = (await r.json()).error.message; } catch (_) { /* not JSON */ }
    throw new Error(message);
  }
  return r;
}
const getJson = async (path) => (await api(path)).json();

function cell(row, text, cls) {
  const td = document.createElement("td");
  td.textContent = text === null || text === undefined ? "–" : String(text);
  if (cls) td.className = cls;
  row.appendChild(td);
  return td;
}
function stateBadge(td, state) {
  td.textContent = "";
  const s = document.createElement("span");
  s.className = "state state-" + state;
  s.textContent = state;
  td.appendChild(s);
}
const utc = (ns) => (ns ? new Date(ns / 1e6).toISOString().replace("T", " ").slice(0, 19) : "–");
function bytes(n) {
  const u = ["B", "KiB", "MiB", "GiB"];
  let i = 0;
  while (n >= 1024 && i < u.length - 1) { n /= 1024; i++; }
  return (i ? n.toFixed(1) : n) + " " + u[i];
}

function setLoggedIn(yes) {
  $("login").hidden = yes;
  $("logout").hidden = !yes;
  $("status").textContent = yes ? "" : "not logged in";
}

// ---- home: devices, sessions, jobs ----------------------------------------------------

async function loadDevices() {
  const devices = await getJson("/devices");
  const body = $("devices-body");
  body.textContent = "";
  for (const d of devices) {
    const tr = document.createElement("tr");
    tr.dataset.device = d.name;
    cell(tr, d.name);
    stateBadge(cell(tr, ""), d.activity);
    cell(tr, d.connected ? "yes" : "no");
    cell(tr, d.rate_hz.toFixed(1), "num");
    cell(tr, d.messages, "num");
    cell(tr, d.drops, "num");
    cell(tr, d.decode_errors, "num");
    cell(tr, d.gaps, "num");
    const s = d.session || d.last_session;
    const td = cell(tr, "");
    if (s) {
      const a = document.createElement("a");
      a.href = "#/sessions/" + s;
      a.textContent = s.slice(0, 13) + (d.session ? " (now)" : " (last)");
      td.appendChild(a);
    }
    body.appendChild(tr);
  }
}

async function loadSessions(append) {
  const page = await getJson("/sessions?limit=50" + (append && cursor ? "&cursor=" + cursor : ""));
  const body = $("sessions-body");
  if (!append) body.textContent = "";
  for (const s of page.items) {
    const tr = document.createElement("tr");
    tr.className = "clickable session-row";
    tr.dataset.sessionId = s.id;
    tr.onclick = () => { location.hash = "#/sessions/" + s.id; };
    cell(tr, s.id);
    stateBadge(cell(tr, ""), s.state);
    cell(tr, s.scenario);
    cell(tr, s.subject);
    cell(tr, utc(s.started_ns));
    cell(tr, s.duration_secs === null ? "–" : s.duration_secs.toFixed(1) + " s", "num");
    cell(tr, s.messages, "num");
    cell(tr, bytes(s.bytes), "num");
    cell(tr, s.error || "", s.error ? "error-text" : "");
    body.appendChild(tr);
  }
  cursor = page.next_cursor;
  $("more").hidden = !cursor;
  document.body.dataset.sessionsLoaded = String(body.children.length);
}

async function loadJobs() {
  const page = await getJson("/jobs?limit=20");
  const body = $("jobs-body");
  body.textContent = "";
  for (const j of page.items) {
    const tr = document.createElement("tr");
    cell(tr, j.id);
    cell(tr, j.kind);
    stateBadge(cell(tr, ""), j.state);
    const p = document.createElement("progress");
    p.max = 1;
    p.value = j.progress;
    const td = cell(tr, "");
    td.appendChild(p);
    td.appendChild(document.createTextNode(" " + j.items_done + "/" + j.items_total));
    cell(tr, (j.params.session_ids || []).length, "num");
    cell(tr, j.error || "");
    body.appendChild(tr);
  }
}

async function loadChoices() {
  const [scenarios, subjects] = await Promise.all([getJson("/scenarios"), getJson("/subjects")]);
  for (const [id, list, key] of [["start-scenario", scenarios, "name"], ["start-subject", subjects, "code"]]) {
    const sel = $(id);
    sel.textContent = "";
    for (const x of list) {
      const o = document.createElement("option");
      o.value = x[key];
      o.textContent = x[key];
      sel.appendChild(o);
    }
  }
}

function parseLabels(text) {
  const labels = {};
  for (const part of text.split(/[\s,]+/).filter(Boolean)) {
    const [k, ...v] = part.split("=");
    labels[k] = v.join("=");
  }
  return labels;
}

// ---- session page ----------------------------------------------------------------------

async function loadSession(id) {
  const s = await getJson("/sessions/" + id);
  $("s-id").textContent = s.id;
  stateBadge($("s-state"), s.state);
  const labels = Object.entries(s.labels).map(([k, v]) => k + "=" + v).join(" ");
  $("s-summary").textContent = `${s.scenario} · ${s.subject} · ${utc(s.started_ns)} · ` +
    `${s.duration_secs === null ? "recording" : s.duration_secs.toFixed(1) + " s"} · ${s.messages} messages · ` +
    `${bytes(s.bytes)}${labels ? " · " + labels : ""}`;
  // Why it ended early (a full disk, a file-size limit) or what went wrong on the way:
  // the writer's error shows while the session is being stopped, then the row's.
  const error = (s.live && s.live.error) || s.error;
  $("s-error").textContent = error ? "error: " + error : "";
  $("s-error").hidden = !error;
  const recording = s.state === "recording";
  $("s-stop").hidden = !recording;
  $("s-annotate").hidden = !recording;
  $("s-download").disabled = recording;
  const rates = {};
  if (s.live) for (const st of s.live.streams) rates[st.topic] = st;
  const body = $("s-streams");
  body.textContent = "";
  for (const st of s.streams) {
    const live = rates[st.topic] || st;
    const tr = document.createElement("tr");
    cell(tr, st.topic);
    cell(tr, st.message_type);
    cell(tr, live.messages, "num");
    cell(tr, live.rate_hz.toFixed(1), "num");
    cell(tr, live.drops, "num");
    cell(tr, live.decode_errors, "num");
    cell(tr, live.gaps, "num");
    cell(tr, bytes(live.bytes), "num");
    body.appendChild(tr);
  }
  const list = (el, items, text) => {
    $(el).textContent = "";
    for (const x of items) {
      const li = document.createElement("li");
      li.textContent = text(x);
      $(el).appendChild(li);
    }
  };
  list("s-annotations", s.annotations, (a) => `${((a.time_ns - s.started_ns) / 1e9).toFixed(3)} s  ${a.label}`);
  list("s-events", s.events, (e) => `${e.kind} ${e.device} ${((e.start_ns - s.started_ns) / 1e9).toFixed(3)} s, ${((e.end_ns - e.start_ns) / 1e6).toFixed(1)} ms`);
  // one line per stream: its lag against the tracker (positive: stamps late)
  list("s-sync-checks", s.sync, (c) => c.lag_ns === null
    ? `${c.stream}: ${c.status.replace(/_/g, " ")} (${c.samples} samples, against ${c.reference})`
    : `${c.stream}: ${c.lag_ns >= 0 ? "+" : ""}${(c.lag_ns / 1e6).toFixed(2)} ± ${(c.uncertainty_ns / 1e6).toFixed(2)} ms late, ${c.status} (${c.used} of ${c.samples} used, against ${c.reference})`);
  if (s.sync.length === 0) list("s-sync-checks", [null], () => "not checked (Sync check runs it as a job)");
  list("s-jobs", s.jobs, (j) => `#${j.id} ${j.kind}: ${j.state} ${(j.progress * 100).toFixed(0)} %${j.error ? " – " + j.error : ""}`);
  return s;
}

async function loadTrajectory(id) {
  const r = await api("/sessions/" + id + "/trajectory.svg");
  $("s-trajectory").innerHTML = await r.text(); // server-rendered, escaped SVG
}

async function download(id) {
  const r = await api("/sessions/" + id + "/mcap");
  const url = URL.createObjectURL(await r.blob());
  const a = document.createElement("a");
  a.href = url;
  a.download = id + ".mcap";
  a.click();
  setTimeout(() => URL.revokeObjectURL(url), 10000);
}

// ---- routing ---------------------------------------------------------------------------

function every(ms, f) {
  const run = () => f().catch((e) => showError(e.message));
  run();
  timers.push(setInterval(run, ms));
}

async function route() {
  timers.forEach(clearInterval);
  timers = [];
  showError("");
  if (!token) { setLoggedIn(false); return; }
  setLoggedIn(true);
  const m = location.hash.match(/^#\/sessions\/([0-9a-f-]{36})$/);
  $("view-home").hidden = !!m;
  $("view-session").hidden = !m;
  if (m) {
    const id = m[1];
    $("s-trajectory").textContent = "loading…";
    $("s-stop").onclick = () => api("/sessions/" + id + "/stop", { method: "POST" }).then(() => loadSession(id)).catch((e) => showError(e.message));
    $("s-download").onclick = () => download(id).catch((e) => showError(e.message));
    $("s-verify").onclick = () => api("/jobs", { method: "POST", body: { kind: "verify", session_ids: [id] } }).then(() => loadSession(id)).catch((e) => showError(e.message));
    $("s-sync").onclick = () => api("/jobs", { method: "POST", body: { kind: "sync_check", session_ids: [id] } }).then(() => loadSession(id)).catch((e) => showError(e.message));
    $("s-annotate").onsubmit = (ev) => {
      ev.preventDefault();
      api("/sessions/" + id + "/annotations", { method: "POST", body: { label: $("s-label").value } })
        .then(() => { $("s-label").value = ""; return loadSession(id); })
        .catch((e) => showError(e.message));
    };
    let lastState = null;
    every(1000, async () => {
      const s = await loadSession(id);
      if (s.state !== lastState) {
        lastState = s.state;
        await loadTrajectory(id);
      }
    });
  } else {
    every(2000, loadDevices);
    every(5000, () => loadSessions(false));
    every(2000, loadJobs);
    loadChoices().catch((e) => showError(e.message));
  }
}

$("login").onsubmit = (ev) => {
  ev.preventDefault();
  token = $("token").value.trim();
  localStorage.setItem("graspdb-token", token);
  route();
};
$("logout").onclick = () => { token = ""; localStorage.removeItem("graspdb-token"); route(); };
$("more").onclick = () => loadSessions(true).catch((e) => showError(e.message));
$("start").onsubmit = (ev) => {
  ev.preventDefault();
  const body = { scenario: $("start-scenario").value, subject: $("start-subject").value, labels: parseLabels($("start-labels").value) };
  const d = parseFloat($("start-duration").value);
  if (d > 0) body.duration_secs = d;
  api("/sessions", { method: "POST", body }).then(async (r) => { location.hash = "#/sessions/" + (await r.json()).id; })
    .catch((e) => showError(e.message));
};
$("new-scenario").onsubmit = (ev) => {
  ev.preventDefault();
  api("/scenarios", { method: "POST", body: { name: $("new-scenario-name").value, task: $("new-scenario-task").value } })
    .then(loadChoices).catch((e) => showError(e.message));
};
$("new-subject").onsubmit = (ev) => {
  ev.preventDefault();
  api("/subjects", { method: "POST", body: { code: $("new-subject-code").value } }).then(loadChoices).catch((e) => showError(e.message));
};
window.addEventListener("hashchange", route);
route();

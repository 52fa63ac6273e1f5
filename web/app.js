// quadftc dashboard: plain JS, no build step, no network beyond this service.
// API: quadftc/api (GET /api/info, /api/scenarios, /api/runs[/{id}[/events|/telemetry]], POST /api/runs,
// /api/runs/{id}/faults, /api/runs/{id}/stop, WebSocket /api/runs/{id}/stream).
"use strict";

const $ = (sel) => document.querySelector(sel);
const el = (tag, props = {}, ...children) => {
  const e = Object.assign(document.createElement(tag), props);
  for (const c of children) e.append(c);
  return e;
};

// ---------------------------------------------------------------------------------------------- API
const TOKEN_KEY = "quadftc.token";
const api = {
  base: "/api",
  headers(json) {
    const h = {};
    if (json) h["Content-Type"] = "application/json";
    const token = localStorage.getItem(TOKEN_KEY);
    if (token) h["Authorization"] = `Bearer ${token}`;
    return h;
  },
  async request(method, path, body) {
    const res = await fetch(this.base + path, {
      method, headers: this.headers(body !== undefined),
      body: body === undefined ? undefined : JSON.stringify(body),
    });
    const text = await res.text();
    let data = null;
    try { data = text ? JSON.parse(text) : null; } catch { data = text; }
    if (!res.ok) {
      if (res.status === 401) $("#token-box").hidden = false;
      throw new Error(`${res.status}: ${errorText(data)}`);
    }
    return data;
  },
  get(path) { return this.request("GET", path); },
  post(path, body) { return this.request("POST", path, body ?? {}); },
  csvUrl(id) { return `${this.base}/runs/${encodeURIComponent(id)}/telemetry?format=csv`; },
  streamUrl(id, every) {
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    return `${proto}//${location.host}${this.base}/runs/${encodeURIComponent(id)}/stream?every=${every}`;
  },
};

function errorText(data) {
  if (data && typeof data === "object") {
    if (Array.isArray(data.detail)) return data.detail.map((d) => `${(d.loc || []).join(".")}: ${d.msg}`).join("; ");
    if (data.detail) return String(data.detail);
  }
  return String(data ?? "");
}

// ---------------------------------------------------------------------------------------------- formatting
const fmt = (x, digits = 3) => {
  if (x === null || x === undefined || Number.isNaN(x)) return "—";
  if (typeof x !== "number") return String(x);
  if (Number.isInteger(x) || Math.abs(x) >= 1000) return x.toFixed(0);
  return x.toPrecision(digits);
};
// The service describes each event (its `description`) and defines the charts (GET /api/charts).
const describeEvent = (e) => e.description ?? `${e.kind} ${JSON.stringify(e.params || {})}`;

// ---------------------------------------------------------------------------------------------- charts
let CHARTS = []; // the dashboard's charts, in their order: {key, title, lines: [{col, label, stroke, dash}]}
let CHART_COLUMNS = ["k", "t"];

function useCharts(defs) {
  CHARTS = defs.filter((c) => c.dashboard !== null).sort((a, b) => a.dashboard - b.dashboard).map((c) => ({
    key: c.key, title: c.title,
    lines: c.lines.map((l) => ({ col: l.column, label: l.label, stroke: l.colour, dash: l.dashed ? [6, 4] : undefined })),
  }));
  CHART_COLUMNS = ["k", "t", ...new Set(CHARTS.flatMap((c) => c.lines.map((l) => l.col)))];
}
const MAX_CHART_POINTS = 2000;

class Series {
  // Rows of the displayed run keyed by step k: history (from CSV) and live (from the stream).
  constructor() { this.clear(); }
  clear() { this.cols = Object.fromEntries(CHART_COLUMNS.map((c) => [c, []])); this.lastK = -1; this.dirty = true; }
  push(row) { // row: {col: value|null}; only rows past the last one are kept (stream after history)
    const k = row.k;
    if (k === null || k === undefined || k <= this.lastK) return;
    for (const c of CHART_COLUMNS) this.cols[c].push(row[c] ?? null);
    this.lastK = k; this.dirty = true;
  }
  get n() { return this.cols.k.length; }
  data(chart) {
    const n = this.n, stride = Math.max(1, Math.ceil(n / MAX_CHART_POINTS));
    const pick = (arr) => { if (stride === 1) return arr.slice(); const out = []; for (let i = 0; i < n; i += stride) out.push(arr[i]); if ((n - 1) % stride) out.push(arr[n - 1]); return out; };
    return [pick(this.cols.t), ...chart.lines.map((l) => pick(this.cols[l.col]))];
  }
}

function makeCharts(box) {
  box.textContent = "";
  return CHARTS.map((chart) => {
    const holder = el("div", { className: "chart" }, el("h3", { textContent: chart.title }));
    holder.dataset.chart = chart.key;
    box.append(holder);
    const width = Math.max(300, holder.clientWidth || 380);
    const opts = {
      width, height: 190, scales: { x: { time: false } }, legend: { live: true },
      series: [{ label: "t [s]" }, ...chart.lines.map((l) => ({ label: l.label, stroke: l.stroke, width: 1.5, dash: l.dash, spanGaps: true }))],
      axes: [{ label: "t [s]", size: 36 }, { size: 56 }],
    };
    const u = new uPlot(opts, [[], ...chart.lines.map(() => [])], holder);
    new ResizeObserver(() => { const w = holder.clientWidth; if (w && Math.abs(w - u.width) > 4) u.setSize({ width: w, height: 190 }); }).observe(holder);
    return { chart, u };
  });
}

// CSV of the whole run (history): only the chart columns are kept.
function parseCsv(text, series) {
  const lines = text.split("\n");
  const header = lines[0].split(",");
  const idx = CHART_COLUMNS.map((c) => header.indexOf(c));
  for (let i = 1; i < lines.length; i++) {
    if (!lines[i]) continue;
    const cells = lines[i].split(",");
    const row = {};
    CHART_COLUMNS.forEach((c, j) => { const s = idx[j] >= 0 ? cells[idx[j]] : ""; row[c] = s === "" ? null : +s; });
    series.push(row);
  }
}

// ---------------------------------------------------------------------------------------------- state
const state = {
  info: null, scenarios: [], runs: [], selected: null, run: null, events: new Map(),
  ws: null, wsRun: null, series: new Series(), charts: [], viewerUrl: null,
};

// ---------------------------------------------------------------------------------------------- runs list
function renderRuns() {
  const body = $("#runs tbody");
  body.textContent = "";
  for (const r of [...state.runs].reverse()) {
    const tr = el("tr", {},
      el("td", { textContent: r.id }), el("td", { textContent: r.name }),
      el("td", {}, el("span", { className: `status ${r.status}`, textContent: r.status })),
      el("td", { textContent: `${Math.round(100 * r.progress)} %` }));
    tr.dataset.run = r.id;
    if (r.id === state.selected) tr.classList.add("selected");
    tr.addEventListener("click", () => select(r.id));
    body.append(tr);
  }
}

async function refreshRuns() {
  try {
    state.runs = await api.get("/runs");
    renderRuns();
    const cur = state.runs.find((r) => r.id === state.selected);
    if (cur) renderRun(cur);
  } catch (err) { console.warn("runs:", err); }
}

// ---------------------------------------------------------------------------------------------- one run
const METRICS = [
  ["rmse_m", "RMSE [m]"], ["fault_time_s", "first fault [s]"], ["max_err_post_fault_m", "max err after fault [m]"],
  ["recovery_time_s", "recovery [s]"], ["final_err_m", "final err [m]"], ["mpc_solves", "MPC solves"],
  ["mpc_fallbacks", "fallbacks"], ["mpc_solve_ms_median", "solve ms (median)"],
  ["thrust_on_bound_frac", "u_T on its bound [%]", 100], ["torque_on_bound_frac", "torque on its bound [%]", 100],
  ["constraints_violated", "constraints violated"],
];

// The run's verdict (metrics outcome, outcome_reason): what the flight did, in words.
function renderVerdict(run) {
  const box = $("#run-verdict"), m = run.metrics || {};
  box.className = `verdict ${m.outcome || "none"}`;
  box.dataset.outcome = m.outcome || "";
  if (!m.outcome_reason) { box.textContent = ""; return; }
  box.textContent = "";
  box.append(el("strong", { textContent: m.outcome ? m.outcome.toUpperCase() : "no verdict" }), ` ${m.outcome_reason}`);
  const windows = m.faults || [];
  if (windows.length) {
    const lines = windows.map((w) => `${w.kind} at ${fmt(w.at_s, 4)} s: peak ${fmt(w.peak_err_m)} m, ` +
      (w.recovery_time_s === null ? "not back within 5 cm" : `back within 5 cm after ${fmt(w.recovery_time_s)} s`));
    box.append(el("span", { className: "windows", textContent: lines.join(" · ") }));
  }
}

// The vehicle the controller modelled (metrics.vehicle): each nominal value with where it came
// from, and how its MPC was solved (another vehicle than Table 1's runs the interpreted solver).
const VEHICLE = [
  ["m", "m [kg]"], ["l", "l [m]"], ["g", "g [m/s²]"], ["Ixx", "Ixx [kg m²]"], ["Iyy", "Iyy [kg m²]"],
  ["Izz", "Izz [kg m²]"], ["T_max", "T_max [N]"],
];
const SOURCES = { table1: "Table 1", fmu: "FMU", upload: "upload", node: "plant node" };
const MPC_RUNS = {
  compiled: "generated C", interpreted: "CasADi's virtual machine", ipopt: "IPOPT's NLP solver", none: "the PID baseline",
};

function renderVehicle(run) {
  const box = $("#run-vehicle"), v = (run.metrics || {}).vehicle;
  box.textContent = "";
  if (!v) return;
  box.append(el("span", { className: "label", textContent: "vehicle modelled:" }));
  const item = (key, text, source) => {
    const span = el("span", { className: "param" }, `${text} `, el("em", { textContent: `(${source})` }));
    span.dataset.param = key;
    box.append(span);
    return span;
  };
  for (const [key, name] of VEHICLE) {
    if (v[key] === null || v[key] === undefined) continue;
    const source = (v.source || {})[key] || "table1";
    const value = String(Number(v[key].toPrecision(5))); // 9.81, not fmt's 9.8100
    item(key, `${name} ${value}`, SOURCES[source] || source).dataset.source = source;
  }
  if (v.mpc) item("mpc", `MPC ${v.mpc}`, MPC_RUNS[v.mpc] || v.mpc).dataset.source = v.mpc;
}

function renderRun(run) {
  state.run = run;
  $("#run-id").textContent = run.id;
  const st = $("#run-status");
  st.textContent = run.status; st.className = `status ${run.status}`;
  $("#progress-bar").style.width = `${Math.round(100 * run.progress)}%`;
  $("#run-line").textContent = `${run.name} · ${run.mode}${run.mode === "realtime" ? ` ×${run.speed}` : ""} · ` +
    `t = ${run.sim_time_s.toFixed(2)} / ${run.duration_s} s · k = ${run.k}` + (run.error ? ` · ${run.error}` : "");
  const dl = $("#metrics");
  dl.textContent = "";
  const m = run.metrics || {};
  for (const [key, name, scale] of METRICS) {
    let v = m[key];
    if (Array.isArray(v)) v = v.length ? v.join(", ") : "none";
    else if (scale && typeof v === "number") v = scale * v;
    dl.append(el("div", {}, el("dt", { textContent: name }), el("dd", { textContent: fmt(v) })));
  }
  renderVerdict(run);
  renderVehicle(run);
  const live = run.status === "running" || run.status === "created";
  $("#fault-btn").disabled = !live;
  $("#stop-btn").disabled = !live;
  $("#csv-link").href = api.csvUrl(run.id);
  $("#json-link").href = `${api.base}/runs/${encodeURIComponent(run.id)}/telemetry?limit=1000`;
  $("#events-link").href = `${api.base}/runs/${encodeURIComponent(run.id)}/events`;
}

function renderEvents(fresh) {
  const body = $("#events tbody");
  body.textContent = "";
  const list = [...state.events.values()].sort((a, b) => a.k - b.k || a.id - b.id);
  for (const e of list) {
    const tr = el("tr", {}, el("td", { textContent: e.t.toFixed(2) }), el("td", { textContent: e.kind }),
      el("td", { textContent: describeEvent(e) }), el("td", { textContent: e.source || "" }));
    tr.dataset.kind = e.kind;
    if (fresh && fresh.has(e.id)) tr.classList.add("fault-new");
    body.append(tr);
  }
}

function addEvents(events) {
  const fresh = new Set();
  for (const e of events) if (!state.events.has(e.id)) { state.events.set(e.id, e); fresh.add(e.id); }
  if (fresh.size) renderEvents(fresh);
}

async function select(id) {
  if (state.selected === id && state.ws) return;
  state.selected = id;
  closeStream();
  state.events = new Map();
  state.series.clear();
  renderEvents();
  renderRuns();
  const run = await api.get(`/runs/${encodeURIComponent(id)}`);
  if (state.selected !== id) return;
  renderRun(run);
  addEvents(await api.get(`/runs/${encodeURIComponent(id)}/events`));
  const live = run.status === "running" || run.status === "created";
  if (live) openStream(run); // the hello's k tells where the history ends
  else await loadHistory(id, null);
}

async function loadHistory(id, upToK) {
  if (upToK === 0) return; // nothing flown before the stream began
  const url = api.csvUrl(id) + (upToK !== null ? `&limit=${upToK}` : "");
  const res = await fetch(url, { headers: api.headers(false) });
  if (!res.ok || state.selected !== id) return;
  const text = await res.text();
  if (state.selected !== id) return;
  const live = state.series;
  const hist = new Series();
  parseCsv(text, hist);
  // history first, then what the stream delivered meanwhile (rows past the history's end)
  const merged = new Series();
  for (let i = 0; i < hist.n; i++) merged.push(Object.fromEntries(CHART_COLUMNS.map((c) => [c, hist.cols[c][i]])));
  for (let i = 0; i < live.n; i++) merged.push(Object.fromEntries(CHART_COLUMNS.map((c) => [c, live.cols[c][i]])));
  state.series = merged;
}

function streamEvery(run) {
  return run.mode === "lockstep" ? 10 : Math.max(1, Math.round(2 * run.speed)); // ≤ ~25 rows/s to draw
}

function openStream(run) {
  const id = run.id;
  const ws = new WebSocket(api.streamUrl(id, streamEvery(run)));
  state.ws = ws; state.wsRun = id;
  $("#stream-state").textContent = "stream: connecting";
  ws.onopen = () => { if (state.ws === ws) $("#stream-state").textContent = "stream: live"; };
  ws.onmessage = (msg) => {
    if (state.ws !== ws) return;
    const m = JSON.parse(msg.data);
    if (m.type === "hello") {
      renderRun(m.run);
      loadHistory(id, m.run.k);
    } else if (m.type === "row") {
      state.series.push(m.row);
      if (state.run) { // cheap live progress between list refreshes
        state.run.k = m.row.k + 1; state.run.sim_time_s = m.row.t;
        state.run.progress = state.run.n_steps ? Math.min(1, state.run.k / state.run.n_steps) : state.run.progress;
        $("#progress-bar").style.width = `${Math.round(100 * state.run.progress)}%`;
      }
    } else if (m.type === "event") {
      addEvents([m.event]);
    } else if (m.type === "status") {
      refreshRuns();
    } else if (m.type === "dropped") {
      $("#stream-state").textContent = `stream: live (${m.total} rows dropped)`;
    }
  };
  ws.onclose = () => {
    if (state.ws !== ws) return;
    state.ws = null;
    $("#stream-state").textContent = "stream: ended";
    refreshRuns();
    api.get(`/runs/${encodeURIComponent(id)}/events`).then(addEvents).catch(() => {});
  };
}

function closeStream() {
  if (state.ws) { const ws = state.ws; state.ws = null; ws.close(); }
  $("#stream-state").textContent = "";
}

function drawCharts() {
  const s = state.series;
  if (!s.dirty) return;
  s.dirty = false;
  for (const { chart, u } of state.charts) u.setData(s.data(chart));
}

// ---------------------------------------------------------------------------------------------- forms
function scenarioByName(name) { return state.scenarios.find((s) => s.name === name); }

// A number field: its value, or an error shown beside it (never a silent 0: Number("") === 0).
// Empty is an error unless the field is optional (then null: "the scenario's", "now").
function fieldError(input, text) {
  let span = input.parentElement.querySelector(`.field-error[data-for="${input.id}"]`);
  if (!span) {
    span = el("span", { className: "field-error", role: "alert" });
    span.dataset.for = input.id; span.dataset.testid = `error-${input.id}`;
    input.after(span);
  }
  span.textContent = text;
  span.hidden = !text;
  input.setAttribute("aria-invalid", text ? "true" : "false");
}

function readNumber(id, { optional = false } = {}) {
  const input = $(id);
  const raw = input.value.trim();
  let error = "";
  let value = null;
  if (input.validity.badInput) error = "not a number";
  else if (raw === "") error = optional ? "" : "required";
  else {
    value = Number(raw);
    const min = input.min === "" ? -Infinity : Number(input.min), max = input.max === "" ? Infinity : Number(input.max);
    if (!Number.isFinite(value)) error = "not a finite number";
    else if (value < min || value > max) error = `must lie in [${input.min || "−∞"}, ${input.max || "∞"}]`;
  }
  fieldError(input, error);
  return { ok: !error, value: error ? null : value };
}

// Reads every field; the values, or null with each bad field marked.
function readNumbers(spec) {
  const out = {};
  let ok = true;
  for (const [key, id, opts] of spec) {
    const r = readNumber(id, opts);
    ok = ok && r.ok;
    out[key] = r.value;
  }
  return ok ? out : null;
}

async function onStart(ev) {
  ev.preventDefault();
  const msg = $("#start-msg");
  const nums = readNumbers([["speed", "#speed"], ["duration_s", "#duration", { optional: true }]]);
  if (!nums) { msg.className = "msg error"; msg.textContent = "fix the marked fields"; return; }
  msg.className = "msg"; msg.textContent = "starting…";
  const name = $("#scenario").value;
  const body = { scenario: name, mode: $("#mode").value, speed: nums.speed };
  if (!$("#adapt").checked) body.controller = { ...(scenarioByName(name)?.spec.controller || {}), adapt: false };
  if (nums.duration_s !== null) body.duration_s = nums.duration_s;
  try {
    const run = await api.post("/runs", body);
    msg.className = "msg ok"; msg.textContent = `started ${run.id}`;
    await refreshRuns();
    await select(run.id);
  } catch (err) { msg.className = "msg error"; msg.textContent = err.message; }
}

const FAULT_FIELDS = {
  rotor_loe: [["effectiveness", "#f-eff"]],
  rotor_bias: [["bias_n", "#f-bias"]],
  gust: [["gx", "#f-gx"], ["gy", "#f-gy"], ["gz", "#f-gz"], ["duration_s", "#f-gdur"]],
  wrench: [["sigma_T", "#f-sT"], ["stx", "#f-stx"], ["sty", "#f-sty"], ["stz", "#f-stz"], ["sigma_T0", "#f-sT0"]],
  mass_rate: [["rate_kg_s", "#f-mrate"]],
  clear: [],
};

// The fault to inject, or null when a field of its kind is empty or invalid (marked beside it).
function faultBody() {
  const kind = $("#fault-kind").value;
  const n = readNumbers([...FAULT_FIELDS[kind], ["at_s", "#f-at", { optional: true }]]);
  if (!n) return null;
  const body = { kind, at_s: n.at_s };
  const rotor = +$("#f-rotor").value;
  if (kind === "rotor_loe") Object.assign(body, { rotor, effectiveness: n.effectiveness });
  if (kind === "rotor_bias") Object.assign(body, { rotor, bias_n: n.bias_n });
  if (kind === "gust") Object.assign(body, { peak_n: [n.gx, n.gy, n.gz], duration_s: n.duration_s, profile: $("#f-gprof").value });
  if (kind === "wrench") Object.assign(body, { sigma_T: n.sigma_T, sigma_tau: [n.stx, n.sty, n.stz], sigma_T0: n.sigma_T0 });
  if (kind === "mass_rate") Object.assign(body, { rate_kg_s: n.rate_kg_s });
  return body;
}

async function onFault(ev) {
  ev.preventDefault();
  const msg = $("#fault-msg");
  if (!state.selected) return;
  const body = faultBody();
  if (!body) { msg.className = "msg error"; msg.textContent = "fix the marked fields: nothing was injected"; return; }
  try {
    const e = await api.post(`/runs/${encodeURIComponent(state.selected)}/faults`, body);
    addEvents([e]);
    const asked = e.requested_t == null ? "" : `, not ${e.requested_t.toFixed(2)} s as asked: the run had computed that far`;
    msg.className = "msg ok"; msg.textContent = `${e.kind} takes effect at k = ${e.k} (t = ${e.t.toFixed(2)} s${asked})`;
  } catch (err) { msg.className = "msg error"; msg.textContent = err.message; }
}

function showFaultFields() {
  const kind = $("#fault-kind").value;
  for (const f of document.querySelectorAll("#fault-form .fields")) f.classList.toggle("on", f.dataset.kind.split(" ").includes(kind));
}

// ---------------------------------------------------------------------------------------------- viewer
function viewerUrl(raw) {
  if (!raw) return null;
  try {
    const u = new URL(raw, location.href);
    if (["127.0.0.1", "localhost", "0.0.0.0", ""].includes(u.hostname) && location.hostname) u.hostname = location.hostname;
    return u.toString();
  } catch { return raw; }
}

function setupViewer(url) {
  state.viewerUrl = url;
  const link = $("#viser-link"), note = $("#viewer-note"), toggle = $("#viewer-toggle");
  if (!url) { note.textContent = "(the service runs without the 3D view)"; toggle.hidden = true; return; }
  link.href = url; link.hidden = false;
  note.textContent = `viser at ${url}`;
  const box = $("#viewer-frame-box"), frame = $("#viewer-frame");
  const show = async (on) => {
    box.hidden = !on; toggle.textContent = on ? "hide" : "show";
    if (on && !frame.src) {
      // with a token, the view's WebSocket needs the view cookie the service sets for the token
      if (state.info?.auth) {
        try { await api.post("/view/session"); } catch (err) { note.textContent = `3D view: ${err.message}`; }
      }
      frame.src = url;
    }
    localStorage.setItem("quadftc.viewer", on ? "1" : "0");
  };
  toggle.addEventListener("click", () => show(box.hidden));
  show(localStorage.getItem("quadftc.viewer") === "1");
}

// ---------------------------------------------------------------------------------------------- start-up
async function init() {
  $("#token").value = localStorage.getItem(TOKEN_KEY) || "";
  $("#token").addEventListener("change", (e) => localStorage.setItem(TOKEN_KEY, e.target.value));
  $("#start-form").addEventListener("submit", onStart);
  $("#fault-form").addEventListener("submit", onFault);
  $("#fault-kind").addEventListener("change", showFaultFields);
  for (const input of document.querySelectorAll("form input[type=number]")) { // marks clear as the user fixes them
    input.addEventListener("input", () => { if (input.getAttribute("aria-invalid") === "true") readNumber(`#${input.id}`, { optional: input.dataset.optional === "1" }); });
  }
  $("#refresh-runs").addEventListener("click", refreshRuns);
  $("#stop-btn").addEventListener("click", async () => {
    try { renderRun(await api.post(`/runs/${encodeURIComponent(state.selected)}/stop`)); } catch (err) { $("#fault-msg").textContent = err.message; }
  });
  $("#scenario").addEventListener("change", () => { $("#scenario-desc").textContent = scenarioByName($("#scenario").value)?.description || ""; });
  showFaultFields();
  try { useCharts(await api.get("/charts")); } catch (err) { console.warn("charts:", err); }
  state.series = new Series();
  state.charts = makeCharts($("#charts"));
  setInterval(drawCharts, 200);
  setInterval(refreshRuns, 2000);

  try {
    state.info = await api.get("/info");
    const i = state.info;
    $("#service-info").textContent = `${i.version === "unknown" ? "" : `v${i.version} · `}${i.live_runs}/${i.max_live_runs} live runs` + (i.auth ? " · token required" : "");
    if (i.auth) $("#token-box").hidden = false;
    if (i.docs_url) $("#docs-link").href = i.docs_url;
    setupViewer(viewerUrl(i.viewer_url));
  } catch (err) { $("#service-info").textContent = `service info unavailable (${err.message})`; setupViewer(null); }

  try {
    state.scenarios = await api.get("/scenarios");
    const sel = $("#scenario");
    for (const s of state.scenarios) sel.append(el("option", { value: s.name, textContent: s.name }));
    sel.value = scenarioByName("paper-fault") ? "paper-fault" : (state.scenarios[0]?.name ?? "");
    sel.dispatchEvent(new Event("change"));
  } catch (err) { $("#start-msg").textContent = `scenarios unavailable (${err.message})`; }

  await refreshRuns();
  const newest = state.runs[state.runs.length - 1];
  if (newest) select(newest.id);
  document.body.dataset.ready = "1";
}

init();

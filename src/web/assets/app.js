// reckon status page: polls the JSON API (docs/web.md) once a second and
// draws everything client-side. Plain JS, no build step, nothing external.
"use strict";

const SVGNS = "http://www.w3.org/2000/svg";
const STATE_TEXT = { unknown: "depth unknown", submerged: "submerged", surfaced: "surfaced, no good fix", good_fix: "surfaced, good GPS fix" };
const STATE_COLOUR = { unknown: "#829ab1", submerged: "#1f6fd1", surfaced: "#c77700", good_fix: "#1e8e3e" };
const TRACK_MAX = 7200;

let track = [];
let trackNext = 0;
let lastStatus = null;
let updates = 0;

function $(id) { return document.getElementById(id); }
function num(v, d) { return (typeof v === "number" && isFinite(v)) ? v.toFixed(d) : "–"; }
function set(id, v, d) {
  const e = $(id);
  e.textContent = num(v, d);
  e.dataset.value = (typeof v === "number") ? String(v) : "";
}
function age(s) {
  if (typeof s !== "number") return "never";
  if (s < 1) return "now";
  if (s < 120) return s.toFixed(0) + " s ago";
  if (s < 7200) return (s / 60).toFixed(0) + " min ago";
  return (s / 3600).toFixed(1) + " h ago";
}
function clock(us, nowUs) {
  // Run time of an event, as "t+MM:SS" (the API carries the run's monotonic µs).
  const s = Math.max(0, us / 1e6);
  const m = Math.floor(s / 60), r = Math.floor(s % 60);
  return "t+" + m + ":" + String(r).padStart(2, "0");
}
function bytes(n) {
  if (typeof n !== "number") return "–";
  if (n < 1024) return n + " B";
  if (n < 1048576) return (n / 1024).toFixed(1) + " KiB";
  return (n / 1048576).toFixed(1) + " MiB";
}
function ids(a) { return a.system_id + ":" + a.component_id; }
function el(tag, attrs, text) {
  const e = document.createElement(tag);
  for (const k in (attrs || {})) e.setAttribute(k, attrs[k]);
  if (text !== undefined) e.textContent = text;
  return e;
}
function sv(tag, attrs, text) {
  const e = document.createElementNS(SVGNS, tag);
  for (const k in (attrs || {})) e.setAttribute(k, attrs[k]);
  if (text !== undefined) e.textContent = text;
  return e;
}
function rows(tbody, list, cells, emptyText, cols) {
  tbody.replaceChildren();
  if (!list.length) {
    const tr = el("tr");
    tr.appendChild(el("td", { colspan: String(cols), class: "empty" }, emptyText));
    tbody.appendChild(tr);
    return;
  }
  for (const item of list) {
    const tr = el("tr");
    for (const c of cells(item)) {
      if (c instanceof Node) { const td = el("td"); td.appendChild(c); tr.appendChild(td); }
      else if (Array.isArray(c)) tr.appendChild(el("td", { class: c[1] }, c[0]));
      else tr.appendChild(el("td", {}, c));
    }
    tbody.appendChild(tr);
  }
}
function dl(node, pairs) {
  node.replaceChildren();
  for (const [k, v] of pairs) { node.appendChild(el("dt", {}, k)); node.appendChild(el("dd", {}, v)); }
}

async function getJson(url) {
  const r = await fetch(url, { cache: "no-store" });
  if (!r.ok) throw new Error(url + ": HTTP " + r.status);
  return r.json();
}

function renderStatus(s) {
  lastStatus = s;
  const st = $("state");
  st.textContent = STATE_TEXT[s.state] || s.state;
  st.dataset.value = s.state;
  st.className = "badge " + s.state;
  const lock = $("lock");
  lock.dataset.value = s.bottom_lock === null ? "" : String(s.bottom_lock);
  lock.textContent = s.bottom_lock === null ? "bottom lock ?" : (s.bottom_lock ? "bottom lock" : "NO bottom lock");
  lock.className = "badge " + (s.bottom_lock === null ? "" : (s.bottom_lock ? "lock-yes" : "lock-no"));
  set("sigma", s.horizontal_sigma_m, 2);
  set("distance", s.distance_since_reset_m, 1);
  set("outputs", s.outputs_per_s, 1);
  $("solutions").textContent = num(s.solutions_per_s, 1);
  const c = s.calibration;
  set("k", c.k, 4);
  set("k-sigma", c.k_sigma, 4);
  set("beta", c.beta_deg, 2);
  set("beta-sigma", c.beta_sigma_deg, 2);
  const p = s.position;
  $("position").textContent = p ? (num(p.lat_deg, 6) + ", " + num(p.lon_deg, 6)) : "no solution yet";
  $("depth").textContent = p ? ("depth " + num(p.depth_m, 1) + " m · heading " + num(p.heading_deg, 1) + "° · " + num(p.speed_m_s, 2) + " m/s") : "";
  $("version").textContent = "reckon " + s.version + " · up " + num(s.uptime_s / 60, 1) + " min";

  rows($("surfacings").tBodies[0], s.surfacings.slice().reverse(), (r) => [
    [String(r.index), "num"],
    clock(r.time_us),
    [r.dr_error_m === null ? "first origin" : num(r.dr_error_m, 2) + " m", "num dr-error"],
    [num(r.distance_m, 1) + " m", "num travelled"],
    [(r.dr_error_m !== null && r.distance_m > 0) ? num(100 * r.dr_error_m / r.distance_m, 2) + " %" : "–", "num"],
    num(r.lat_deg, 6) + ", " + num(r.lon_deg, 6),
  ], "no origin reset yet", 6);

  rows($("sensors").tBodies[0], s.sensors, (p) => [
    p.name, p.device,
    (p.detected && p.detected !== p.protocol) ? p.protocol + " → " + p.detected : p.protocol,
    [p.state, "st-" + p.state],
    [num(p.samples_per_s, 1), "num"], [String(p.samples), "num"],
    [String(p.rejects), "num"], age(p.last_sample_age_s) + (p.last_error ? " · " + p.last_error : ""),
  ], "no sensor port", 8);

  const l = s.link;
  const lc = l.counters;
  const rates = Object.entries(l.rates_hz).filter(([, v]) => v > 0).sort((a, b) => b[1] - a[1]).slice(0, 8)
    .map(([k, v]) => k + " " + v.toFixed(1)).join(", ");
  dl($("link"), [
    ["state", l.connected ? "connected" + (l.peer ? " (" + l.peer + ")" : "") : "down" + (l.last_disconnect ? ": " + l.last_disconnect : "")],
    ["system id", l.system_id === null ? "–" : String(l.system_id)],
    ["heartbeat", age(l.heartbeat_age_s)],
    ["reboots seen", String(l.reboots)],
    ["frames", String(l.frames)],
    ["rates (Hz)", rates || "–"],
    ["rejected", "CRC " + lc.crc_failed + " · unknown id " + lc.unknown_id + " · signature " + lc.bad_signature + " · undecodable " + lc.undecodable],
    ["bytes skipped", String(lc.skipped_bytes)],
    ["other systems / components", lc.other_system + " / " + lc.other_component],
    ["unbound frames", String(lc.unbound)],
    ["other autopilots", l.other_autopilots.length ? l.other_autopilots.map(ids).join(", ") + " (ignored)" : "none"],
  ].concat(l.refused_autopilots.length ? [["not bound", l.refused_autopilots.length + " autopilots heard (" + l.refused_autopilots.map(ids).join(", ") + "): set [mavlink] system_id"]] : []));
  const r = s.recorder;
  dl($("recorder"), [
    ["state", r.enabled ? "recording" : "off"],
    ["current file", r.current_file || "–"],
    ["size", bytes(r.bytes)],
    ["dropped", String(r.dropped)],
  ]);

  const ul = $("messages");
  ul.replaceChildren();
  if (!s.messages.length) ul.appendChild(el("li", { class: "empty" }, "nothing yet"));
  for (const m of s.messages) {
    const li = el("li");
    li.appendChild(el("span", { class: "age" }, age(m.age_s)));
    li.appendChild(el("span", { class: "sev sev-" + m.severity }, m.kind === "held_back" ? m.severity + " (held back)" : m.kind === "link" ? "link " + m.severity : m.severity));
    li.appendChild(el("span", {}, m.text + (m.count > 1 ? "  ×" + m.count : "")));
    ul.appendChild(li);
  }
}

function renderTrack() {
  const svg = $("track");
  svg.replaceChildren();
  const W = 600, H = 420, pad = 28;
  const s = lastStatus;
  const surf = s ? s.surfacings : [];
  const pos = s && s.position;
  const sigma = s ? s.horizontal_sigma_m : null;
  if (!track.length && !pos) {
    svg.appendChild(sv("text", { x: W / 2, y: H / 2, "text-anchor": "middle", fill: "#6b7785" }, "no track yet"));
    return;
  }
  let minE = Infinity, maxE = -Infinity, minN = Infinity, maxN = -Infinity;
  const grow = (n, e, r) => { minE = Math.min(minE, e - r); maxE = Math.max(maxE, e + r); minN = Math.min(minN, n - r); maxN = Math.max(maxN, n + r); };
  for (const p of track) grow(p.north_m, p.east_m, 0);
  for (const f of surf) grow(f.north_m, f.east_m, 0);
  if (pos) grow(pos.north_m, pos.east_m, (typeof sigma === "number") ? sigma : 0);
  const span = Math.max(maxE - minE, maxN - minN, 10);
  const scale = Math.min((W - 2 * pad) / Math.max(maxE - minE, 1e-9), (H - 2 * pad) / Math.max(maxN - minN, 1e-9), (W - 2 * pad) / 10);
  const cE = (minE + maxE) / 2, cN = (minN + maxN) / 2;
  const X = (e) => W / 2 + (e - cE) * scale;
  const Y = (n) => H / 2 - (n - cN) * scale;
  // Grid at a round spacing.
  const raw = span / 6, mag = Math.pow(10, Math.floor(Math.log10(raw)));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((v) => v >= raw) || raw;
  const g = sv("g", { stroke: "#e4e9ef", "stroke-width": "1" });
  for (let e = Math.ceil((cE - W / 2 / scale) / step) * step; X(e) <= W; e += step) g.appendChild(sv("line", { x1: X(e), y1: 0, x2: X(e), y2: H }));
  for (let n = Math.ceil((cN - H / 2 / scale) / step) * step; Y(n) >= 0; n += step) g.appendChild(sv("line", { x1: 0, y1: Y(n), x2: W, y2: Y(n) }));
  svg.appendChild(g);
  svg.appendChild(sv("text", { x: 8, y: H - 8, fill: "#6b7785", "font-size": "11" }, "grid " + step + " m"));
  svg.appendChild(sv("text", { x: W - 14, y: 18, fill: "#6b7785", "font-size": "12", "text-anchor": "middle" }, "N↑"));
  // Track, coloured by state, split where the state changes.
  let seg = [], segState = null;
  const flush = () => {
    if (seg.length > 1) svg.appendChild(sv("polyline", { points: seg.join(" "), fill: "none", stroke: STATE_COLOUR[segState] || "#829ab1", "stroke-width": "2", "stroke-linejoin": "round" }));
  };
  for (const p of track) {
    const xy = X(p.east_m).toFixed(1) + "," + Y(p.north_m).toFixed(1);
    if (p.state !== segState) { if (seg.length) { const last = seg[seg.length - 1]; flush(); seg = [last]; } else { seg = []; } segState = p.state; }
    seg.push(xy);
  }
  flush();
  for (const f of surf) {
    const x = X(f.east_m), y = Y(f.north_m), r = 6;
    svg.appendChild(sv("polygon", { points: [x, y - r, x + r, y, x, y + r, x - r, y].join(" "), fill: "#ffd166", stroke: "#102a43", "stroke-width": "1.2", class: "surfacing" }));
    svg.appendChild(sv("text", { x: x + 8, y: y - 6, "font-size": "11", fill: "#102a43" }, String(f.index)));
  }
  if (pos) {
    const x = X(pos.east_m), y = Y(pos.north_m);
    if (typeof sigma === "number") svg.appendChild(sv("circle", { cx: x, cy: y, r: Math.max(sigma * scale, 2), fill: "rgba(31,111,209,0.12)", stroke: "#1f6fd1", "stroke-dasharray": "4 3", id: "sigma-circle" }));
    svg.appendChild(sv("circle", { cx: x, cy: y, r: 4.5, fill: "#c5221f", stroke: "#fff", "stroke-width": "1.5" }));
  }
}

function plotHistory(svg, hist, key, sigKey, digits, label) {
  svg.replaceChildren();
  const W = 360, H = 170, l = 58, r = 10, t = 16, b = 24;
  svg.appendChild(sv("text", { x: 4, y: 12, "font-size": "11", fill: "#6b7785" }, label));
  if (!hist.length) {
    svg.appendChild(sv("text", { x: W / 2, y: H / 2, "text-anchor": "middle", fill: "#6b7785", "font-size": "12" }, "no identification yet"));
    return;
  }
  let lo = Infinity, hi = -Infinity;
  for (const h of hist) { lo = Math.min(lo, h[key] - h[sigKey]); hi = Math.max(hi, h[key] + h[sigKey]); }
  if (!(hi > lo)) { lo -= 1e-3; hi += 1e-3; }
  const m = (hi - lo) * 0.1; lo -= m; hi += m;
  const inner = 18; // keep the first and last points off the axes
  const X = (i) => l + inner + (hist.length === 1 ? (W - l - r - 2 * inner) / 2 : i * (W - l - r - 2 * inner) / (hist.length - 1));
  const Y = (v) => t + (hi - v) * (H - t - b) / (hi - lo);
  svg.appendChild(sv("line", { x1: l, y1: t, x2: l, y2: H - b, stroke: "#c2ccd6" }));
  svg.appendChild(sv("line", { x1: l, y1: H - b, x2: W - r, y2: H - b, stroke: "#c2ccd6" }));
  for (const v of [lo + m, (lo + hi) / 2, hi - m]) {
    svg.appendChild(sv("text", { x: l - 4, y: Y(v) + 4, "text-anchor": "end", "font-size": "10", fill: "#6b7785" }, v.toFixed(digits)));
    svg.appendChild(sv("line", { x1: l, y1: Y(v), x2: W - r, y2: Y(v), stroke: "#eef1f5" }));
  }
  hist.forEach((h, i) => {
    const x = X(i);
    svg.appendChild(sv("line", { x1: x, y1: Y(h[key] - h[sigKey]), x2: x, y2: Y(h[key] + h[sigKey]), stroke: "#1f6fd1", "stroke-width": "1.5" }));
    svg.appendChild(sv("circle", { cx: x, cy: Y(h[key]), r: 4, fill: h.adopted ? "#1f6fd1" : "#fff", stroke: "#1f6fd1", "stroke-width": "1.5" }));
    svg.appendChild(sv("text", { x: x, y: H - b + 14, "text-anchor": "middle", "font-size": "10", fill: "#6b7785" }, "S" + h.surfacing));
  });
}

function renderCalibration(c) {
  plotHistory($("cal-k"), c.history, "k", "k_sigma", 4, "k ± 1σ");
  plotHistory($("cal-beta"), c.history, "beta_deg", "beta_sigma_deg", 2, "β (°) ± 1σ");
  const n = c.history.length, adopted = c.history.filter((h) => h.adopted).length;
  $("cal-note").textContent = n ? (n + " identification(s), " + adopted + " adopted (filled); S = surfacing number") : "k and β are identified at each surfacing with a good fix";
}

function renderLogs(l) {
  rows($("logs").tBodies[0], l.logs, (f) => {
    const a = el("a", { href: f.url.replace(/^\//, ""), download: f.name }, f.name);
    return [a, [bytes(f.bytes), "num"]];
  }, l.enabled ? "no log yet" : "recorder off", 2);
}

async function tick(n) {
  const conn = $("conn");
  try {
    const [s, t] = await Promise.all([getJson("api/status"), getJson("api/track?since=" + trackNext)]);
    if (t.points.length && trackNext > 0 && t.points[0].seq !== trackNext) track = []; // history was trimmed
    track = track.concat(t.points);
    if (track.length > TRACK_MAX) track = track.slice(track.length - TRACK_MAX);
    trackNext = t.next;
    renderStatus(s);
    renderTrack();
    if (n % 2 === 0 || updates === 0) renderCalibration(await getJson("api/calibration"));
    if (n % 10 === 0 || updates === 0) renderLogs(await getJson("api/logs"));
    updates += 1;
    document.body.dataset.loaded = String(updates);
    conn.textContent = "live · updated " + new Date().toLocaleTimeString();
    conn.className = "conn";
  } catch (e) {
    conn.textContent = "no contact with reckon (" + e.message + ")";
    conn.className = "conn down";
  }
}

let n = 0;
async function loop() {
  await tick(n++);
  setTimeout(loop, 1000);
}
loop();

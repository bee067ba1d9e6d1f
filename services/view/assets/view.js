// clearance operator display. Receives one frame (JSON) per display period over a WebSocket
// from the view process and draws it; sends nothing back but for the audio pause button (a POST
// with this run's token, which the view passes to the alert stage: it silences the sound only).
// Silence is shown as silence: no frame for LOST_MS means the display is not live.
"use strict";

const LOST_MS = 350; // + the 50 ms watchdog period: said within 0.4 s
const PLOT_S = 30;
const $ = (id) => document.getElementById(id);

let lastFrameAt = 0;
let frame = null;
let connected = false;
const history = []; // {t, axis, surface, neural, state}

// ---- connection -------------------------------------------------------------------------
function connect() {
  const scheme = location.protocol === "https:" ? "wss:" : "ws:";
  let ws;
  try {
    ws = new WebSocket(scheme + "//" + location.host + "/ws");
  } catch (e) {
    setTimeout(connect, 500);
    return;
  }
  ws.onopen = () => { connected = true; };
  ws.onmessage = (ev) => {
    let f;
    try { f = JSON.parse(ev.data); } catch (e) { return; }
    lastFrameAt = performance.now();
    frame = f;
    record(f);
    render();
  };
  ws.onclose = () => { connected = false; setTimeout(connect, 500); };
  ws.onerror = () => { try { ws.close(); } catch (e) { /* closing anyway */ } };
}

// ---- state, numbers, tables ---------------------------------------------------------------
const metres = (v) => (v === null || v === undefined ? "--" : v.toFixed(3) + " m");

function setText(id, text) {
  const el = $(id);
  if (el.textContent !== text) el.textContent = text;
}

// The banner's colour and flashing follow the alarm priority (view.css); the marks (!!! high,
// !! medium) and the words say it without colour. Setting the same class again would restart
// the flashing, so it is set only when it changes.
function showState(state, reason, linkText, lost, priority, marks, words) {
  priority = priority || "none";
  let cls = "nodata";
  if (state === "SAFE") cls = "safe";
  else if (state !== "NO DATA") cls = priority === "medium" ? "medium" : "high";
  const banner = $("banner");
  if (banner.className !== cls) banner.className = cls;
  setText("state", marks ? marks + " " + state : state);
  setText("priority", words || "");
  setText("reason", reason);
  setText("link", linkText);
  $("link").className = lost ? "lost" : "";
  if (document.body.dataset.state !== state) {
    shownStates.push({ state: state, reason: reason });
    if (shownStates.length > 64) shownStates.shift();
  }
  document.body.dataset.state = state;
  document.body.dataset.priority = state === "NO DATA" ? "none" : priority;
}

// The states this page has shown, oldest first (the last 64, each with its reason): what the
// operator saw, for a look from the console and for the browser tests, whose polling on a busy
// machine may miss a state the page showed for a second.
const shownStates = [];
window.clearanceShownStates = shownStates;

// ---- the audio pause --------------------------------------------------------------------
const TOKEN = (document.querySelector("meta[name=clearance-pause-token]") || {}).content || "";
let pauseAsked = 0;

function countdown(s) {
  const t = Math.ceil(s);
  return Math.floor(t / 60) + ":" + String(t % 60).padStart(2, "0");
}

function showPause(f, lost) {
  const paused = !lost && f && f.audio_paused_s !== null && f.audio_paused_s !== undefined;
  const p = $("paused");
  p.hidden = !paused;
  if (paused) setText("paused", "AUDIO PAUSED " + countdown(f.audio_paused_s));
  const sounding = !lost && f && f.live && f.priority !== "none";
  // Asked a moment ago: wait for the alert's answer before offering it again.
  $("pause").disabled = !sounding || paused || performance.now() - pauseAsked < 2000;
}

$("pause").addEventListener("click", () => {
  pauseAsked = performance.now();
  $("pause").disabled = true;
  fetch("/pause", { method: "POST", headers: { "X-Clearance-Token": TOKEN }, body: "" })
    .then((r) => { if (!r.ok) r.text().then((t) => setText("paused", t.trim())); })
    .catch(() => { /* the frames say whether the pause took */ });
});

function render() {
  const f = frame;
  if (!f) return;
  const lost = performance.now() - lastFrameAt > LOST_MS;
  if (lost) return; // the watchdog shows it
  const reason = f.reasons.length ? f.reasons.join(" · ") : "arms clear";
  const link = f.live ? "live" : "pipeline silent";
  const words = f.priority_words === "no alarm" ? "" : f.priority_words + (f.escalated ? ", escalated" : "");
  showState(f.state, reason, link, !f.live, f.priority, f.marks, words);
  showPause(f, false);
  // The alert stage cannot sound its alarm: said until it can.
  $("no-sound").hidden = !f.no_sound;
  setText("axis", metres(f.axis_m));
  setText("surface", metres(f.surface_m));
  setText("neural", metres(f.neural_m));
  // The mesh clearance only where the distance stage computes it ([distance] mesh = true).
  $("mesh-box").hidden = f.mesh_m === null || f.mesh_m === undefined;
  setText("mesh", metres(f.mesh_m));
  $("axis").dataset.value = f.axis_m === null ? "" : String(f.axis_m);
  for (const id of ["axis", "surface", "neural", "mesh"]) $(id).classList.toggle("old", !f.live);
  const p = f.axis_pair;
  const many = f.arm_count > 2;
  // Two arms read as they always did; more name the pair's arms.
  const pairText = !p ? "--" : many
    ? "arm " + p.arms[0] + " link " + p.links[0] + " ↔ arm " + p.arms[1] + " link " + p.links[1]
    : "robot 1 link " + p.links[0] + " ↔ robot 2 link " + p.links[1];
  setText("pair", pairText);
  renderPairs(f);
  setText("threshold", f.warn_m.toFixed(2) + " m axis to axis");
  setText("seq", f.seq ? "sample " + f.seq : "--");
  renderHealth(f);
  drawScene(f);
  drawPlot();
}

// Every arm's colour in the scene, the matrix and the hint (arms 1 and 2 as with two arms).
const ARM_COLOURS = ["#4d8ff2", "#f29a33", "#2fc4a8", "#c77dff"];
const ARM_COLOUR_NAMES = ["blue", "orange", "teal", "violet"];
const HINT2 = "robot 1 blue, robot 2 orange (link meshes), closest links red · drag to turn, double-click to reset";

// The pair matrix beside the plot (three or more arms): each pair's axis distance and closest
// links; the closest pair framed and starred, a pair below the warning threshold red and marked "!" (never colour alone).
function renderPairs(f) {
  const box = $("pairs-box");
  const many = f.arm_count > 2;
  box.hidden = !many;
  const hint = many
    ? f.arms.map((_, k) => "arm " + (k + 1) + " " + ARM_COLOUR_NAMES[k]).join(", ") +
      ", closest links red · drag to turn, double-click to reset"
    : HINT2;
  setText("hint", hint);
  if (!many) return;
  const n = f.arm_count;
  const cell = new Map(f.pairs.map((p) => [p.arms[0] + "-" + p.arms[1], p]));
  // The upper triangle only (rows arm 1..n-1, columns arm 2..n): compact beside the plot.
  let html = "<thead><tr><th></th>";
  for (let j = 2; j <= n; j++) {
    html += "<th><span class=\"swatch\" style=\"background:" + ARM_COLOURS[j - 1] + "\"></span>arm " + j + "</th>";
  }
  html += "</tr></thead><tbody>";
  for (let i = 1; i < n; i++) {
    html += "<tr><th><span class=\"swatch\" style=\"background:" + ARM_COLOURS[i - 1] + "\"></span>arm " + i + "</th>";
    for (let j = 2; j <= n; j++) {
      if (j <= i) { html += "<td class=\"diag\"></td>"; continue; }
      const key = i + "-" + j;
      const p = cell.get(key);
      const cls = ["axis"];
      if (p && p.closest) cls.push("closest");
      if (p && p.below) cls.push("below");
      const v = p ? p.axis_m : null;
      const marks = (p && p.closest ? "★ " : "") + metres(v) + (p && p.below ? " !" : "");
      const links = p && p.links[0] ? "<small>links " + p.links[0] + "·" + p.links[1] + "</small>" : "";
      html += "<td class=\"" + cls.join(" ") + "\" data-pair=\"" + key + "\" data-value=\"" +
        (v === null || v === undefined ? "" : String(v)) + "\">" + marks + links + "</td>";
    }
    html += "</tr>";
  }
  html += "</tbody>";
  const t = $("pairs");
  if (t.dataset.html !== html) { t.innerHTML = html; t.dataset.html = html; }
  const c = f.pairs.find((p) => p.closest);
  setText("pairs-note", c
    ? "★ closest: arm " + c.arms[0] + " and arm " + c.arms[1] + " · ! below " + f.warn_m.toFixed(2) + " m"
    : "no valid distances");
  t.classList.toggle("old", !f.live);
}

function renderHealth(f) {
  const rows = f.health.map((s) => {
    const bad = !s.healthy ? " class=\"bad\"" : "";
    return "<tr" + bad + "><td>" + esc(s.name) + "</td><td>" + esc(s.status) + "</td><td>" + s.pid +
      "</td><td>" + s.restarts + "</td><td>" + esc(s.faults.join(", ") || "none") + "</td></tr>";
  });
  if (!f.health_live) rows.unshift("<tr class=\"bad\"><td colspan=\"5\">no Health from the supervisor</td></tr>");
  const html = rows.join("");
  const body = $("health").tBodies[0];
  if (body.dataset.html !== html) { body.innerHTML = html; body.dataset.html = html; }
  const lat = f.latency_us.map(([name, v]) =>
    "<tr><td>" + name.replace(/_/g, " ") + "</td><td>" + (v ? v[0].toFixed(0) : "--") + "</td><td>" +
    (v ? v[1].toFixed(0) : "--") + "</td></tr>").join("");
  const lbody = $("latency").tBodies[0];
  if (lbody.dataset.html !== lat) { lbody.innerHTML = lat; lbody.dataset.html = lat; }
}

function esc(s) {
  return String(s).replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", "\"": "&quot;" }[c]));
}

// The display's own watchdog: the view process (or the network to it) fell silent.
setInterval(() => {
  const age = performance.now() - lastFrameAt;
  if (frame === null || age > LOST_MS) {
    const why = connected ? "no frame from the view process for " + (age / 1000).toFixed(1) + " s"
      : "lost the pipeline display: the view process is not reachable";
    const last = frame && frame.live ? " (last state " + frame.state + ")" : "";
    showState("NO DATA", frame === null ? "connecting to the view process" : why + last, "LOST", true);
    showPause(frame, true);
    for (const id of ["axis", "surface", "neural", "mesh"]) $(id).classList.add("old");
  }
}, 50);

// ---- plot: the last 30 s -----------------------------------------------------------------
function record(f) {
  const t = f.t_ms / 1000;
  if (history.length && t < history[history.length - 1].t) history.length = 0; // view restarted
  history.push({ t, axis: f.axis_m, surface: f.surface_m, neural: f.neural_m, state: f.live ? f.state : "NO DATA" });
  while (history.length && history[0].t < t - PLOT_S) history.shift();
}

function fitCanvas(c) {
  const r = window.devicePixelRatio || 1;
  const w = Math.max(1, Math.round(c.clientWidth * r));
  const h = Math.max(1, Math.round(c.clientHeight * r));
  if (c.width !== w || c.height !== h) { c.width = w; c.height = h; }
  return r;
}

const STATE_COLOUR = { SAFE: "#1f7a3a", WARNING: "#f2b600", FAULT: "#c4162a", "NO DATA": "#555" };
const SERIES = [["axis", "#4ea1ff", "axis"], ["surface", "#b5e86b", "surface"], ["neural", "#e07bff", "neural"]];

function drawPlot() {
  const c = $("plot");
  const r = fitCanvas(c);
  const g = c.getContext("2d");
  const W = c.width, H = c.height;
  g.clearRect(0, 0, W, H);
  const L = 58 * r, R = 12 * r, T = 30 * r, B = 30 * r;
  const now = history.length ? history[history.length - 1].t : 0;
  let ymax = 0.5;
  for (const h of history) for (const [k] of SERIES) if (h[k] !== null && h[k] > ymax) ymax = h[k];
  ymax = Math.min(2.0, Math.ceil(ymax * 5) / 5);
  const x = (t) => L + ((t - (now - PLOT_S)) / PLOT_S) * (W - L - R);
  const y = (v) => T + (1 - Math.max(-0.05, Math.min(v, ymax)) / ymax) * (H - T - B);
  g.font = (13 * r) + "px sans-serif";
  // state strip along the bottom
  for (let i = 1; i < history.length; i++) {
    g.fillStyle = STATE_COLOUR[history[i].state] || "#555";
    g.fillRect(x(history[i - 1].t), H - B + 6 * r, x(history[i].t) - x(history[i - 1].t) + 1, 8 * r);
  }
  // grid
  g.strokeStyle = "#2e343b"; g.fillStyle = "#9aa4ae"; g.lineWidth = 1;
  for (let v = 0; v <= ymax + 1e-9; v += ymax > 1 ? 0.5 : 0.1) {
    g.beginPath(); g.moveTo(L, y(v)); g.lineTo(W - R, y(v)); g.stroke();
    g.fillText(v.toFixed(1) + " m", 6 * r, y(v) + 4 * r);
  }
  for (let s = 0; s <= PLOT_S; s += 5) {
    const xs = x(now - PLOT_S + s);
    g.fillText((s - PLOT_S) + " s", xs - 12 * r, H - 2 * r);
  }
  // threshold
  if (frame) {
    g.strokeStyle = "#ff4d4d"; g.lineWidth = 2 * r; g.setLineDash([8 * r, 6 * r]);
    g.beginPath(); g.moveTo(L, y(frame.warn_m)); g.lineTo(W - R, y(frame.warn_m)); g.stroke();
    g.setLineDash([]);
    g.fillStyle = "#ff4d4d";
    g.fillText("warning " + frame.warn_m.toFixed(2) + " m", W - R - 120 * r, y(frame.warn_m) - 6 * r);
  }
  // series
  for (const [k, colour] of SERIES) {
    g.strokeStyle = colour; g.lineWidth = 2.5 * r; g.beginPath();
    let pen = false;
    for (const h of history) {
      if (h[k] === null) { pen = false; continue; }
      if (pen) g.lineTo(x(h.t), y(h[k])); else g.moveTo(x(h.t), y(h[k]));
      pen = true;
    }
    g.stroke();
  }
  // legend
  let lx = L;
  for (const [, colour, name] of SERIES) {
    g.fillStyle = colour; g.fillRect(lx, 10 * r, 14 * r, 4 * r);
    g.fillStyle = "#e8eaed"; g.fillText(name, lx + 18 * r, 16 * r);
    lx += 90 * r;
  }
  g.fillStyle = "#9aa4ae"; g.fillText("distance, last 30 s", W - R - 140 * r, 16 * r);
}

// ---- 3D scene: capsules in an orthographic view ------------------------------------------
// Seen orthographically, a capsule's outline is exactly a line of width 2r with round caps,
// so each link is drawn as such a line, far links first.
const cam = { az: -0.55, el: 0.42, scale: null, centre: null };
const CAM0 = { az: cam.az, el: cam.el };

function basis() {
  const ca = Math.cos(cam.az), sa = Math.sin(cam.az), ce = Math.cos(cam.el), se = Math.sin(cam.el);
  return {
    e: [ce * ca, ce * sa, se],        // towards the viewer
    r: [-sa, ca, 0],                  // screen right
    u: [-se * ca, -se * sa, ce],      // screen up
  };
}
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];

function fitScene(f, W, H) {
  // Fit the arms once, then follow slowly: the picture must not jitter.
  const pts = f.arms.flat();
  if (!pts.length) return;
  const lo = [0, 1, 2].map((i) => Math.min(...pts.map((p) => p[i])) - 0.25);
  const hi = [0, 1, 2].map((i) => Math.max(...pts.map((p) => p[i])) + 0.25);
  const centre = [0, 1, 2].map((i) => (lo[i] + hi[i]) / 2);
  const span = Math.max(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
  const scale = Math.min(W, H) / span;
  if (cam.scale === null) { cam.scale = scale; cam.centre = centre; return; }
  const k = 0.02;
  cam.scale += (Math.min(cam.scale, scale) - cam.scale) * 0.2 + (scale - cam.scale) * k * 0.2;
  cam.centre = cam.centre.map((c, i) => c + (centre[i] - c) * k);
}

function shade(hex, f) {
  const n = parseInt(hex.slice(1), 16);
  const ch = [(n >> 16) & 255, (n >> 8) & 255, n & 255].map((v) => Math.round(Math.min(255, v * f)));
  return "rgb(" + ch.join(",") + ")";
}

function drawScene(f) {
  const c = $("scene");
  const r = fitCanvas(c);
  const g = c.getContext("2d");
  const W = c.width, H = c.height;
  g.clearRect(0, 0, W, H);
  if (!f.arms.length) {
    c.dataset.links = "";
    g.fillStyle = "#9aa4ae"; g.font = (18 * r) + "px sans-serif";
    g.fillText("no valid arm geometry", 20 * r, 40 * r);
    return;
  }
  fitScene(f, W, H);
  const B = basis();
  const P = (p) => {
    const d = sub(p, cam.centre);
    return [W / 2 + cam.scale * dot(d, B.r), H / 2 - cam.scale * dot(d, B.u), dot(d, B.e)];
  };
  // floor grid at z = 0 around robot 1's base
  g.strokeStyle = "#2a3036"; g.lineWidth = 1 * r;
  for (let v = -1; v <= 2.0001; v += 0.25) {
    let a = P([v, -1, 0]), b = P([v, 1.5, 0]);
    g.beginPath(); g.moveTo(a[0], a[1]); g.lineTo(b[0], b[1]); g.stroke();
    a = P([-1, v - 0.5, 0]); b = P([2, v - 0.5, 0]);
    g.beginPath(); g.moveTo(a[0], a[1]); g.lineTo(b[0], b[1]); g.stroke();
  }
  // base frame axes of robot 1
  const o = P([0, 0, 0]);
  [[[0.2, 0, 0], "#ff5555"], [[0, 0.2, 0], "#55ff55"], [[0, 0, 0.2], "#5599ff"]].forEach(([v, col]) => {
    const q = P(v);
    g.strokeStyle = col; g.lineWidth = 2 * r; g.beginPath(); g.moveTo(o[0], o[1]); g.lineTo(q[0], q[1]); g.stroke();
  });
  const colours = ARM_COLOURS;
  const meshes = f.meshes || [];
  if (meshes.length) drawMeshes(g, f, meshes, P, colours, r);
  const links = [];
  const drawn = [];
  f.arms.forEach((chain, arm) => {
    // With the meshes drawn, only the instrument (link 8) is still a capsule.
    let count = 0;
    for (let i = meshes.length ? 7 : 0; i + 1 < chain.length; i++) {
      const a = P(chain[i]), b = P(chain[i + 1]);
      const hot = isHot(f.axis_pair, arm, i + 1);
      links.push({ a, b, depth: (a[2] + b[2]) / 2, rad: f.radii[i] || 0.03, colour: hot ? "#ff3030" : colours[arm] });
      count++;
    }
    drawn.push(count);
  });
  // What was drawn, per arm (read by the tests beside the pixels).
  c.dataset.links = drawn.join(",");
  links.sort((p, q) => p.depth - q.depth);
  g.lineCap = "round";
  for (const l of links) {
    const w = Math.max(2 * r, 2 * l.rad * cam.scale);
    g.strokeStyle = "#0b0d10"; g.lineWidth = w + 3 * r;
    g.beginPath(); g.moveTo(l.a[0], l.a[1]); g.lineTo(l.b[0], l.b[1]); g.stroke();
    g.strokeStyle = shade(l.colour, 0.8); g.lineWidth = w;
    g.beginPath(); g.moveTo(l.a[0], l.a[1]); g.lineTo(l.b[0], l.b[1]); g.stroke();
    g.strokeStyle = shade(l.colour, 1.25); g.lineWidth = w * 0.35;
    g.beginPath(); g.moveTo(l.a[0] - w * 0.18, l.a[1] - w * 0.18); g.lineTo(l.b[0] - w * 0.18, l.b[1] - w * 0.18); g.stroke();
  }
  // the closest pair: witness points and the line between them, always on top (the meshes'
  // surface-to-surface pair where the distance stage computes it)
  const p = f.mesh_pair || f.axis_pair;
  if (p) {
    const a = P(p.witness[0]), b = P(p.witness[1]);
    g.strokeStyle = "#ffffff"; g.lineWidth = 3 * r; g.setLineDash([6 * r, 4 * r]);
    g.beginPath(); g.moveTo(a[0], a[1]); g.lineTo(b[0], b[1]); g.stroke(); g.setLineDash([]);
    for (const q of [a, b]) {
      g.fillStyle = "#ff3030"; g.strokeStyle = "#fff"; g.lineWidth = 2 * r;
      g.beginPath(); g.arc(q[0], q[1], 7 * r, 0, 2 * Math.PI); g.fill(); g.stroke();
    }
    g.fillStyle = "#fff"; g.font = "bold " + (20 * r) + "px sans-serif";
    g.fillText(p.distance_m.toFixed(3) + " m", (a[0] + b[0]) / 2 + 12 * r, (a[1] + b[1]) / 2 - 10 * r);
  }
}

// The convex hull of 2D points (monotone chain), counter-clockwise.
function hull2(pts) {
  const p = pts.slice().sort((a, b) => a[0] - b[0] || a[1] - b[1]);
  if (p.length < 3) return p;
  const cross = (o, a, b) => (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
  const lower = [], upper = [];
  for (const q of p) {
    while (lower.length >= 2 && cross(lower[lower.length - 2], lower[lower.length - 1], q) <= 0) lower.pop();
    lower.push(q);
  }
  for (let i = p.length - 1; i >= 0; i--) {
    const q = p[i];
    while (upper.length >= 2 && cross(upper[upper.length - 2], upper[upper.length - 1], q) <= 0) upper.pop();
    upper.push(q);
  }
  return lower.slice(0, -1).concat(upper.slice(0, -1));
}

// Link (or mesh body) `link` of arm `arm` (0-based) is one of the pair's closest two.
function isHot(pair, arm, link) {
  if (!pair) return false;
  const arms = pair.arms || [1, 2];
  return (arms[0] === arm + 1 && pair.links[0] === link) || (arms[1] === arm + 1 && pair.links[1] === link);
}

// Each convex part of the link meshes: the projection of a convex body is the convex hull of
// its projected vertices; far parts first. The closest bodies (mesh pair, else the axis pair's
// links) in red.
function drawMeshes(g, f, meshes, P, colours, r) {
  const hot = f.mesh_pair || f.axis_pair;
  const parts = meshes.map((m) => {
    const q = m.points.map(P);
    const depth = q.reduce((s, v) => s + v[2], 0) / Math.max(1, q.length);
    const red = isHot(hot, m.arm, m.body);
    return { outline: hull2(q), depth, colour: red ? "#ff3030" : colours[m.arm] };
  });
  parts.sort((a, b) => a.depth - b.depth);
  for (const part of parts) {
    if (part.outline.length < 3) continue;
    g.beginPath();
    g.moveTo(part.outline[0][0], part.outline[0][1]);
    for (const v of part.outline.slice(1)) g.lineTo(v[0], v[1]);
    g.closePath();
    g.fillStyle = shade(part.colour, 0.85); g.fill();
    g.strokeStyle = "#0b0d10"; g.lineWidth = 1.5 * r; g.stroke();
  }
}

// orbit with the mouse (or a finger); double-click resets
(function orbit() {
  const c = $("scene");
  let drag = null;
  c.addEventListener("pointerdown", (e) => { drag = [e.clientX, e.clientY]; c.setPointerCapture(e.pointerId); });
  c.addEventListener("pointerup", () => { drag = null; });
  c.addEventListener("pointermove", (e) => {
    if (!drag) return;
    cam.az -= (e.clientX - drag[0]) * 0.008;
    cam.el = Math.max(-1.4, Math.min(1.4, cam.el + (e.clientY - drag[1]) * 0.008));
    drag = [e.clientX, e.clientY];
    if (frame) drawScene(frame);
  });
  c.addEventListener("dblclick", () => { cam.az = CAM0.az; cam.el = CAM0.el; if (frame) drawScene(frame); });
})();

window.addEventListener("resize", () => { if (frame) { drawScene(frame); drawPlot(); } });
connect();

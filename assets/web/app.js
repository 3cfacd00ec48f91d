// tgpo's live dashboard: the learner's figures over server-sent events (/api/events), the
// training curves (/api/curves) and a 3D player of one test jump (/api/jump), drawn on canvases
// with no library: the robot's boxes, cylinders and spheres, flat-shaded, far to near.
"use strict";

const token = new URLSearchParams(location.search).get("token");
const withToken = (path) =>
  token ? path + (path.includes("?") ? "&" : "?") + "token=" + encodeURIComponent(token) : path;
const api = async (path) => {
  const r = await fetch(withToken(path), { cache: "no-store" });
  if (!r.ok) throw new Error(path + ": " + r.status + " " + (await r.text()));
  return r.json();
};
const $ = (id) => document.getElementById(id);
const fmt = (v, d = 0) => (v === undefined || v === null || Number.isNaN(v) ? "–" : Number(v).toFixed(d));
const pct = (v) => fmt(100 * v, 0) + " %";
// Text from peers (actor host names, table names) goes into the page as text, never as markup.
const esc = (v) => String(v).replace(/[&<>"']/g, (c) => `&#${c.charCodeAt(0)};`);

// ---------- live figures ----------
let status = null;
function showStatus(s) {
  status = s;
  const max = s.max_episodes > 0 ? " / " + s.max_episodes : "";
  $("episodes").textContent = s.episodes + max;
  $("updates").textContent = s.updates;
  $("updates_per_s").textContent = fmt(s.updates_per_s, 0);
  $("env_steps_per_s").textContent = fmt(s.env_steps_per_s, 0);
  $("policy_version").textContent = s.policy_version;
  $("lag").textContent = fmt(s.mean_policy_lag_updates, 0);
  const j = s.jumps || {};
  $("z_i").textContent = fmt(j.mean_z_i, 3);
  $("x_i").textContent = fmt(j.mean_x_i, 3);
  $("lift_off").textContent = pct(j.lift_off_rate);
  $("landed").textContent = pct(j.landed_rate);
  $("alpha").textContent = fmt(s.alpha_take_off, 3) + " / " + fmt(s.alpha_flight_landing, 3);
  const u = Math.round(s.uptime_s);
  $("uptime").textContent = Math.floor(u / 60) + ":" + String(u % 60).padStart(2, "0");
  $("run_dir").textContent = s.run_dir;
  $("replay").innerHTML = (s.replay ? s.replay.tables : [])
    .map((t) => `<tr><td>${esc(t.name)}</td><td>${t.size}</td><td>${t.inserted}</td></tr>`)
    .join("");
  $("actors").innerHTML = s.actors
    .map(
      (a) =>
        `<tr><td>${a.actor_id}</td><td>${esc(a.role)}</td><td>${esc(a.hostname)}:${a.pid}</td><td>${esc(a.transport)}</td>` +
        `<td>${a.episodes}</td><td>${a.policy_lag_updates}</td><td>${fmt(a.seconds_since_heartbeat, 1)} s ago</td></tr>`
    )
    .join("");
  const b = s.best;
  if (b && b.validation) {
    const v = b.validation;
    const jumps = (f) => `${fmt(f.mean_displacement_m, 3)} m forward, ${fmt(f.mean_height_m, 3)} m high, ` +
      `${pct(f.success_rate)} landed and standing`;
    $("best").innerHTML =
      `version ${b.policy_version} at episode ${b.episodes} (${fmt(b.seconds / 60, 1)} min): ` +
      (v.nominal ? `nominal ${jumps(v.nominal)}` : jumps(v)) +
      (v.drawn ? `; in drawn worlds ${jumps(v.drawn)}` : "") + (b.passes_bar ? " — passes the bar" : "");
  } else if (b) {
    $("best").textContent = `version ${b.policy_version}, score ${fmt(b.score, 3)}`;
  }
  maybeReloadJump();
}

function connect() {
  const es = new EventSource(withToken("/api/events"));
  es.onopen = () => { $("conn").textContent = "live"; $("conn").className = "muted"; };
  es.onmessage = (e) => showStatus(JSON.parse(e.data));
  es.onerror = () => { $("conn").textContent = "disconnected, retrying"; $("conn").className = "down"; };
}

// ---------- charts ----------
function chart(canvas, series, opts = {}) {
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  canvas.width = w * dpr; canvas.height = h * dpr;
  const g = canvas.getContext("2d");
  g.scale(dpr, dpr);
  g.clearRect(0, 0, w, h);
  const pad = { l: 44, r: 10, t: 8, b: 20 };
  const xs = series.flatMap((s) => s.x), ys = series.flatMap((s) => s.y).filter(Number.isFinite);
  if (xs.length === 0) { g.fillStyle = "#6b7585"; g.fillText("no data yet", pad.l, h / 2); return; }
  const x0 = Math.min(...xs), x1 = Math.max(...xs, x0 + 1);
  let y0 = opts.ymin ?? Math.min(...ys, ...(opts.hlines || []).map((l) => l.y));
  let y1 = opts.ymax ?? Math.max(...ys, ...(opts.hlines || []).map((l) => l.y));
  if (y1 - y0 < 1e-9) { y0 -= 0.5; y1 += 0.5; }
  const X = (x) => pad.l + ((x - x0) / (x1 - x0)) * (w - pad.l - pad.r);
  const Y = (y) => h - pad.b - ((y - y0) / (y1 - y0)) * (h - pad.t - pad.b);
  g.strokeStyle = "#d8dde5"; g.fillStyle = "#6b7585"; g.font = "11px system-ui"; g.lineWidth = 1;
  for (let k = 0; k <= 4; k++) {
    const y = y0 + ((y1 - y0) * k) / 4;
    g.beginPath(); g.moveTo(pad.l, Y(y)); g.lineTo(w - pad.r, Y(y)); g.stroke();
    g.fillText(Math.abs(y1 - y0) < 5 ? y.toFixed(2) : y.toFixed(0), 4, Y(y) + 4);
  }
  g.fillText(String(Math.round(x0)), pad.l, h - 5);
  g.fillText(String(Math.round(x1)) + (opts.xlabel ? " " + opts.xlabel : ""), w - pad.r - 90, h - 5);
  for (const l of opts.hlines || []) {
    g.setLineDash([4, 4]); g.strokeStyle = l.color;
    g.beginPath(); g.moveTo(pad.l, Y(l.y)); g.lineTo(w - pad.r, Y(l.y)); g.stroke(); g.setLineDash([]);
  }
  let lx = pad.l + 6;
  for (const s of series) {
    g.strokeStyle = s.color; g.lineWidth = 1.6; g.beginPath();
    s.x.forEach((x, i) => { if (Number.isFinite(s.y[i])) (i ? g.lineTo(X(x), Y(s.y[i])) : g.moveTo(X(x), Y(s.y[i]))); });
    g.stroke();
    g.fillStyle = s.color; g.fillText(s.label, lx, pad.t + 10); lx += g.measureText(s.label).width + 14;
  }
}

let curves = null;
async function loadCurves() {
  try {
    curves = await api("/api/curves");
    drawCurves();
  } catch (e) { console.warn(e); }
}
function drawCurves() {
  if (!curves || !curves.episode) return;
  const x = curves.episode;
  // A target-conditioned run has no one target: its episodes' targets are drawn from ranges.
  const t = status ? status.target : null;
  chart($("chart_jump"), [
    { x, y: curves.z_i, color: "#2a6fdb", label: "z_i (m)" },
    { x, y: curves.x_i, color: "#e0812a", label: "x_i (m)" },
  ], { xlabel: "episodes", hlines: t ? [{ y: t[1], color: "#2a6fdb" }, { y: t[0], color: "#e0812a" }] : [] });
  chart($("chart_rates"), [
    { x, y: curves.lifted_off, color: "#2a6fdb", label: "lift-off" },
    { x, y: curves.touched_down, color: "#3a9d5d", label: "touch-down" },
  ], { ymin: 0, ymax: 1, xlabel: "episodes" });
  chart($("chart_returns"), [
    { x, y: curves.return_take_off, color: "#2a6fdb", label: "take-off" },
    { x, y: curves.return_flight_landing, color: "#e0812a", label: "flight-landing" },
  ], { xlabel: "episodes" });
  const v = curves.validation;
  if (v && v.episodes) {
    // The nominal jumps (what the bar reads) solid colours, the drawn worlds' lighter.
    const series = v.nominal_height_m ? [
      { x: v.episodes, y: v.nominal_height_m, color: "#2a6fdb", label: "height, nominal (m)" },
      { x: v.episodes, y: v.nominal_displacement_m, color: "#e0812a", label: "forward, nominal (m)" },
      { x: v.episodes, y: v.nominal_success_rate, color: "#3a9d5d", label: "standing, nominal" },
      { x: v.episodes, y: v.drawn_height_m, color: "#9bb8ee", label: "height, drawn worlds" },
      { x: v.episodes, y: v.drawn_displacement_m, color: "#f0c095", label: "forward, drawn worlds" },
      { x: v.episodes, y: v.drawn_success_rate, color: "#a3d4b2", label: "standing, drawn worlds" },
    ] : [
      { x: v.episodes, y: v.mean_height_m, color: "#2a6fdb", label: "height (m)" },
      { x: v.episodes, y: v.mean_displacement_m, color: "#e0812a", label: "forward (m)" },
      { x: v.episodes, y: v.success_rate, color: "#3a9d5d", label: "standing" },
    ];
    chart($("chart_validation"), series, { ymin: 0, xlabel: "episodes" });
  }
}

// ---------- the 3D player ----------
const COLORS = { trunk: [70, 86, 110], leg: [120, 130, 145], foot: [40, 40, 44] };
const LIGHT = norm([0.35, -0.45, 0.82]);
function norm(a) { const n = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / n, a[1] / n, a[2] / n]; }
function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
function rotate(q, v) {
  const u = [q[3], q[4], q[5]], w = q[6];
  const t = cross(u, v).map((c) => 2 * c);
  const c = cross(u, t);
  return [v[0] + w * t[0] + c[0], v[1] + w * t[1] + c[1], v[2] + w * t[2] + c[2]];
}
function place(pose, p) { const r = rotate(pose, p); return [r[0] + pose[0], r[1] + pose[1], r[2] + pose[2]]; }

// The faces of a solid at a pose: [{pts, normal}], as the GIF renderer draws them.
function faces(solid, pose) {
  const out = [];
  if (solid.shape === "box") {
    const h = solid.half;
    for (let axis = 0; axis < 3; axis++) for (const sign of [-1, 1]) {
      const u = (axis + 1) % 3, v = (axis + 2) % 3;
      const corner = (su, sv) => { const p = [0, 0, 0]; p[axis] = sign * h[axis]; p[u] = su * h[u]; p[v] = sv * h[v]; return place(pose, p); };
      const n = [0, 0, 0]; n[axis] = sign;
      out.push({ pts: [corner(-1, -1), corner(1, -1), corner(1, 1), corner(-1, 1)], normal: rotate(pose, n) });
    }
  } else if (solid.shape === "cylinder") {
    const S = 14, r = solid.radius, hh = solid.half_height;
    const ring = (y) => [...Array(S).keys()].map((k) => { const t = (k * 2 * Math.PI) / S; return place(pose, [r * Math.cos(t), y, r * Math.sin(t)]); });
    const bottom = ring(-hh), top = ring(hh);
    for (let k = 0; k < S; k++) {
      const k1 = (k + 1) % S, t = ((k + 0.5) * 2 * Math.PI) / S;
      out.push({ pts: [bottom[k], bottom[k1], top[k1], top[k]], normal: rotate(pose, [Math.cos(t), 0, Math.sin(t)]) });
    }
    out.push({ pts: top, normal: rotate(pose, [0, 1, 0]) });
    out.push({ pts: bottom, normal: rotate(pose, [0, -1, 0]) });
  }
  return out;
}

const player = {
  jump: null, frame: 0, pos: 0, dirty: true, playing: true, az: Math.atan2(-1.0, 0.55), el: 0.38, zoom: 1,
  shadow: document.createElement("canvas"), loadedAt: 0, loadedVersion: -1, bestVersion: -1, loading: false,
};

function camera(canvas) {
  const c = [Math.cos(player.el) * Math.cos(player.az), Math.cos(player.el) * Math.sin(player.az), Math.sin(player.el)];
  const fwd = [-c[0], -c[1], -c[2]];
  const right = norm(cross(fwd, [0, 0, 1]));
  const up = cross(right, fwd);
  const j = player.jump;
  const xs = j ? j.frames.map((f) => f.poses[j.trunk][0]) : [0];
  const target = [(Math.min(...xs) + Math.max(...xs)) / 2, 0, 0.45];
  const scale = (canvas.clientWidth / 2.4) * player.zoom;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  return {
    toCam: c,
    project: (p) => { const d = [p[0] - target[0], p[1] - target[1], p[2] - target[2]]; return [w / 2 + scale * dot(d, right), h / 2 - scale * dot(d, up)]; },
    depth: (p) => dot([p[0] - target[0], p[1] - target[1], p[2] - target[2]], fwd),
    scale,
  };
}

function poly(g, pts) { g.beginPath(); pts.forEach((p, i) => (i ? g.lineTo(p[0], p[1]) : g.moveTo(p[0], p[1]))); g.closePath(); }
const rgb = (c, k) => `rgb(${c.map((v) => Math.max(0, Math.min(255, Math.round(v * k)))).join(",")})`;

function drawPlayer() {
  const canvas = $("player");
  const dpr = window.devicePixelRatio || 1;
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (canvas.width !== w * dpr) { canvas.width = w * dpr; canvas.height = h * dpr; }
  const g = canvas.getContext("2d");
  g.setTransform(dpr, 0, 0, dpr, 0, 0);
  g.fillStyle = "#ecf0f5"; g.fillRect(0, 0, w, h);
  const j = player.jump;
  if (!j) return;
  const cam = camera(canvas);
  const f = j.frames[player.frame];
  const start = j.frames[0].poses[j.trunk][0];
  // Ground with a 0.1 m grid, the start and the target line.
  const x0 = start - 0.8, x1 = start + j.target[0] + 0.9;
  const G = (x, y) => cam.project([x, y, 0]);
  g.fillStyle = "#d6cebe"; poly(g, [G(x0, -0.6), G(x1, -0.6), G(x1, 0.6), G(x0, 0.6)]); g.fill();
  g.strokeStyle = "#beb5a4"; g.lineWidth = 0.7;
  for (let x = Math.ceil(x0 * 10) / 10; x <= x1; x += 0.1) { poly(g, [G(x, -0.6), G(x, 0.6)]); g.stroke(); }
  for (let y = -0.6; y <= 0.6001; y += 0.1) { poly(g, [G(x0, y), G(x1, y)]); g.stroke(); }
  g.lineWidth = 2; g.strokeStyle = "#c83c32"; poly(g, [G(start + j.target[0], -0.6), G(start + j.target[0], 0.6)]); g.stroke();
  // Shadows along the light, one layer.
  const sh = player.shadow;
  if (sh.width !== canvas.width || sh.height !== canvas.height) { sh.width = canvas.width; sh.height = canvas.height; }
  const s = sh.getContext("2d");
  s.setTransform(1, 0, 0, 1, 0, 0); s.clearRect(0, 0, sh.width, sh.height);
  s.setTransform(dpr, 0, 0, dpr, 0, 0); s.fillStyle = "#000";
  const ground = (p) => { const t = p[2] / LIGHT[2]; return cam.project([p[0] - LIGHT[0] * t, p[1] - LIGHT[1] * t, 0]); };
  const items = [];
  j.solids.forEach((solid, i) => {
    const pose = f.poses[i];
    const color = COLORS[solid.part] || COLORS.leg;
    if (solid.shape === "ball") {
      const c = [pose[0], pose[1], pose[2]];
      const p = ground(c); s.beginPath(); s.arc(p[0], p[1], solid.radius * cam.scale, 0, 7); s.fill();
      items.push({ depth: cam.depth(c), ball: true, c, r: solid.radius, color });
    }
    for (const face of faces(solid, pose)) {
      poly(s, face.pts.map(ground)); s.fill();
      if (dot(face.normal, cam.toCam) <= 0) continue;
      const n = face.pts.length;
      const mid = face.pts.reduce((a, p) => [a[0] + p[0] / n, a[1] + p[1] / n, a[2] + p[2] / n], [0, 0, 0]);
      items.push({ depth: cam.depth(mid), face, color });
    }
  });
  g.globalAlpha = 0.28; g.drawImage(sh, 0, 0, w, h); g.globalAlpha = 1;
  // The trunk's path so far.
  g.strokeStyle = "#5a78aa"; g.lineWidth = 1.2; g.beginPath();
  for (let k = 0; k <= player.frame; k++) {
    const p = cam.project(j.frames[k].poses[j.trunk]);
    k ? g.lineTo(p[0], p[1]) : g.moveTo(p[0], p[1]);
  }
  g.stroke();
  items.sort((a, b) => b.depth - a.depth);
  for (const it of items) {
    if (it.ball) {
      const p = cam.project(it.c), r = it.r * cam.scale;
      g.fillStyle = rgb(it.color, 1); g.beginPath(); g.arc(p[0], p[1], r, 0, 7); g.fill();
      g.fillStyle = rgb(it.color, 2.2); g.beginPath(); g.arc(p[0] - 0.3 * r, p[1] - 0.3 * r, 0.4 * r, 0, 7); g.fill();
    } else {
      const light = 0.38 + 0.62 * Math.max(0, dot(it.face.normal, LIGHT));
      poly(g, it.face.pts.map(cam.project));
      g.fillStyle = rgb(it.color, light); g.fill();
      g.strokeStyle = rgb(it.color, 0.6); g.lineWidth = 0.6; g.stroke();
    }
  }
  const phase = f.phase || "settle";
  g.fillStyle = "#1d2430"; g.font = "12px system-ui";
  g.fillText(`${player.jumpLabel} · ${phase.replace("_", "-")} · t = ${(player.frame * j.dt).toFixed(2)} s`, 10, 18);
  $("clock").textContent = (player.frame * j.dt).toFixed(2) + " s";
  $("timeline").value = player.frame;
  canvas.dataset.frame = player.frame;
}

async function loadJump(which) {
  if (player.loading) return;
  player.loading = true;
  try {
    const j = await api("/api/jump?policy=" + which + (player.view ? "&seed=" + player.seed : ""));
    j.trunk = j.solids.findIndex((s) => s.part === "trunk");
    player.jump = j;
    player.pos = 0;
    player.dirty = true;
    player.loadedAt = Date.now();
    player.loadedVersion = j.version;
    player.jumpLabel = player.view ? `saved policy, test seed ${j.seed}` : `${which} policy, version ${j.version}`;
    $("timeline").max = j.frames.length - 1;
    $("player").dataset.frames = j.frames.length;
    $("player").dataset.version = j.version;
    const r = j.jump;
    $("jump_info").textContent =
      `test seed ${j.seed}: ${fmt(r.displacement_m, 3)} m forward, ${fmt(r.height_m, 3)} m high, ` +
      (r.success ? "landed and standing" : "failed: " + (r.failure || "?")) +
      ` · target ${fmt(j.target[0], 2)} m, ${fmt(j.target[1], 2)} m · drag to turn, wheel to zoom`;
  } catch (e) {
    $("jump_info").textContent = String(e.message || e);
  } finally {
    player.loading = false;
  }
}

// The evaluator's jump of a newer validated policy at most every 15 s; the best one when a new
// best is kept.
function maybeReloadJump() {
  if (!status) return;
  const which = $("which").value;
  if (which === "newest") {
    const v = status.jump_version;
    if (v > 0 && v !== player.loadedVersion && Date.now() - player.loadedAt > 15000) loadJump("newest");
  } else if (status.best && status.best.policy_version !== player.bestVersion) {
    player.bestVersion = status.best.policy_version;
    loadJump("best");
  }
}

// Plays at 2/3 speed (one 10 ms control step every 15 ms of the clock) and draws at most ~30
// times a second, only when the frame or the camera changed; requestAnimationFrame stops in a
// hidden tab, so a page left open in the background costs the machine nothing.
let lastTick = null, lastDraw = -1e9;
function tick(now) {
  requestAnimationFrame(tick);
  const j = player.jump;
  if (j && player.playing && lastTick !== null) player.pos = (player.pos + (now - lastTick) / 15) % j.frames.length;
  lastTick = now;
  if (now - lastDraw < 33) return;
  const frame = j ? Math.floor(player.pos) : 0;
  if (frame === player.frame && !player.dirty) return;
  player.frame = frame;
  player.dirty = false;
  lastDraw = now;
  drawPlayer();
}
const redraw = () => { player.dirty = true; };

function setupPlayer() {
  const canvas = $("player");
  let drag = null;
  canvas.addEventListener("pointerdown", (e) => { drag = [e.clientX, e.clientY, player.az, player.el]; canvas.setPointerCapture(e.pointerId); });
  canvas.addEventListener("pointermove", (e) => {
    if (!drag) return;
    player.az = drag[2] - (e.clientX - drag[0]) * 0.01;
    player.el = Math.max(0.02, Math.min(1.5, drag[3] + (e.clientY - drag[1]) * 0.01));
    redraw();
  });
  canvas.addEventListener("pointerup", () => { drag = null; });
  canvas.addEventListener("wheel", (e) => { e.preventDefault(); player.zoom = Math.max(0.3, Math.min(4, player.zoom * Math.exp(-e.deltaY * 0.001))); redraw(); }, { passive: false });
  $("play").onclick = () => { player.playing = !player.playing; $("play").textContent = player.playing ? "pause" : "play"; };
  $("timeline").oninput = (e) => { player.pos = Number(e.target.value); player.playing = false; $("play").textContent = "play"; };
  $("which").onchange = () => { player.bestVersion = -1; player.loadedAt = 0; loadJump($("which").value); };
  $("next").onclick = () => { player.seed += 1; loadJump("checkpoint"); };
}

// A learner's page trains live; `actor view` (mode "view") shows a saved policy's test jumps.
async function start() {
  setupPlayer();
  requestAnimationFrame(tick);
  let s;
  try {
    s = await api("/api/status");
  } catch (e) {
    $("conn").textContent = String(e.message || e);
    $("conn").className = "down";
    return;
  }
  if (s.mode === "view") {
    document.body.classList.add("view");
    $("conn").textContent = "saved policy " + s.checkpoint;
    player.view = true;
    player.seed = s.seed;
    loadJump("checkpoint");
    return;
  }
  showStatus(s);
  connect();
  loadJump("newest");
  loadCurves();
  setInterval(loadCurves, 10000);
  window.addEventListener("resize", () => { drawCurves(); redraw(); });
}

start();

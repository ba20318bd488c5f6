// zbvideo studio: the page. No build step, no dependency; every picture and curve
// comes from the server (the library), the page only draws and sends settings.
"use strict";

const $ = (id) => document.getElementById(id);
const S = {                 // the page's settings
  info: null, frame: 0, lambda: 0.5, useMu: false, mu: 0.5, dirs: [], framing: "",
  interp: "", layout: "beside", fullres: false, heat: "", grid: false, plan: false,
  keys: [], selected: -1, smoothing: 0, ring: null, curve: null,
};
let reqN = 0;

// -- requests -------------------------------------------------------------------------------
function status(text, error) {
  const s = $("status");
  s.textContent = text;
  s.className = error ? "error" : "";
}

// The token, from the page the server sent: a POST carries it in a header (the cookie
// alone, which any page on this machine's address would send too, never writes).
const TOKEN = (document.querySelector('meta[name="zbvideo-token"]') || {}).content || "";

async function api(path, body) {
  const opt = body === undefined ? {} : {
    method: "POST", body: JSON.stringify(body),
    headers: { "Content-Type": "application/json", "X-Studio-Token": TOKEN } };
  const r = await fetch(path, opt);
  const data = await r.json();
  if (!r.ok) throw new Error(data.error || r.statusText);
  return data;
}

function frameTime(n) {       // exact seconds of frame n, as "num/den" text
  const rate = S.info.rate;
  return rate ? `${n * rate[1]}/${rate[0]}` : "0";
}
function seconds(n) {
  const rate = S.info.rate;
  return rate ? n * rate[1] / rate[0] : 0;
}
function frameOf(t) {
  const rate = S.info.rate;
  return rate ? Math.round(t * rate[0] / rate[1]) : 0;
}

function lambdaParams() {    // the λ of the view: keys, μ, directions or one λ
  const p = {};
  if (S.keys.length) {
    p.keys = JSON.stringify(S.keys);
    if (S.smoothing > 0) p.smoothing = String(S.smoothing);
  } else if (S.useMu) {
    p.mu = S.mu.toFixed(2);
  } else if (S.dirs.length) {
    p.lambda_at = S.dirs.map(([d, l]) => `${+d.toFixed(1)}:${l.toFixed(2)}`).join(",");
  } else {
    p.lambda = S.lambda.toFixed(2);
  }
  if (S.framing) p.framing = S.framing;
  if (S.interp) p.interp = S.interp;
  return p;
}

// The pictures take the room the other rows leave, so the page fits the window.
function layoutPictures() {
  const w0 = S.info.width, h0 = S.info.height, stage = $("stage");
  const n = S.layout === "beside" ? 2 : 1;
  const maxW = (stage.clientWidth - (n - 1) * 6) / n;
  // Everything but the pictures: the header, the rows under them, margins and captions.
  const rest = ["header", "scrub", "timelineBox", "lower"]
    .reduce((h, id) => h + (id === "header" ? document.querySelector("header") : $(id)).offsetHeight, 0);
  const maxH = Math.max(120, window.innerHeight - rest - 52);
  const w = Math.max(64, Math.floor(Math.min(maxW, maxH * w0 / h0)));
  for (const id of ["origBox", "corrBox"]) $(id).style.width = `${w}px`;
  return w;
}

function displaySize() {     // the corrected picture at the page's size (its aspect kept)
  const w0 = S.info.width, h0 = S.info.height;
  const box = layoutPictures() || 640;
  const w = Math.max(16, Math.min(w0, Math.round(box * (window.devicePixelRatio || 1))));
  return `${w}x${Math.max(16, Math.round(w * h0 / w0))}`;
}

function frameUrl(original, scale) {
  const p = { t: frameTime(S.frame) };
  if (scale) {                 // a quick, smaller picture (the page scales it up)
    const [w, h] = displaySize().split("x").map(Number);
    p.size = `${Math.max(16, Math.round(w * scale))}x${Math.max(16, Math.round(h * scale))}`;
  } else if (!S.fullres) p.size = displaySize();
  if (original) {
    p.original = "1";
  } else {
    Object.assign(p, lambdaParams());
    if (S.heat) p.overlay = S.heat;
  }
  return "/api/frame?" + new URLSearchParams(p).toString();
}

// One request in flight per picture; the latest settings win. Loading a URL answers a
// promise: true once it is shown (or newer settings replaced it), false when it failed.
function loader(img) {
  let want = null, busy = false, waiters = [];
  const settle = (url, ok) => {
    waiters = waiters.filter((w) => {
      if (w.url === url) { w.res(ok); return false; }
      if (w.url !== want) { w.res(true); return false; }   // superseded
      return true;
    });
  };
  img.addEventListener("load", () => {
    busy = false; img.dataset.loaded = img.src;
    if (img.id === "corrected") drawGrid();
    if (img.id === "original") drawPlan();
    settle(img.getAttribute("src"), true);
    if (want && want !== img.getAttribute("src")) go();
    else status(`frame ${S.frame} (${seconds(S.frame).toFixed(3)} s)`);
  });
  img.addEventListener("error", async () => {
    busy = false;
    settle(img.getAttribute("src"), false);
    try { await api(img.getAttribute("src")); } catch (e) { status(e.message, true); }
    if (want && want !== img.getAttribute("src")) go();
  });
  function go() {
    if (busy || !want) return;
    if (want === img.getAttribute("src") && img.dataset.loaded === img.src) { settle(want, true); return; }
    busy = true; img.dataset.loaded = "";
    img.setAttribute("src", want);
  }
  return (url) => {
    want = url;
    const shown = new Promise((res) => waiters.push({ url, res }));
    go();
    return shown;
  };
}
let loadCorrected, loadOriginal;

// Progressive: while a control moves, the picture comes first at half the display size
// as a JPEG (a quarter of the pixels to correct, quicker to write; the page scales it
// up); once the settings rest for 200 ms, as the PNG at the display size that is byte
// for byte `zbvideo preview`'s.
let curveTimer = null, settleTimer = null;
function refresh() {
  const exact = frameUrl(false);
  loadCorrected(frameUrl(false, 0.5) + "&fmt=jpeg");
  clearTimeout(settleTimer);
  if (!P.on) settleTimer = setTimeout(() => loadCorrected(exact), 200);  // playing: quick only
  if (S.layout !== "corrected") loadOriginal(frameUrl(true) + "&fmt=jpeg");
  clearTimeout(curveTimer);
  curveTimer = setTimeout(updateCurves, 30);
  showKeyInfo();
  drawDial(); drawTimeline();
}

async function updateCurves() {
  const body = Object.assign({ t: frameTime(S.frame) }, lambdaParams());
  if (body.keys) body.keys = S.keys;
  try {
    const c = await api("/api/curves", body);
    S.ring = c.ring; S.curve = c.curve;
    $("command").textContent = c.command;
    $("lambdaInEffect").textContent = `λ in effect: ${c.lambda}`;
    drawDial(); drawTimeline();
  } catch (e) { status(e.message, true); }
}

// -- play -----------------------------------------------------------------------------------
// Steps through the clip as fast as the frames arrive: the next frame is asked for when
// the previous one is shown (the quick JPEG), so the rate is what this machine allows.
const P = { on: false, times: [], shown: 0 };
function lastFrame() { return Math.max(0, (S.info.frames || 1) - 1); }
function setPlaying(on) {
  if (on === P.on) return;
  P.on = on;
  $("play").textContent = on ? "❚❚ pause" : "▶ play";
  document.body.dataset.playing = on ? "1" : "";
  if (on) {
    clearTimeout(settleTimer);
    if (S.frame >= lastFrame()) S.frame = 0;
    P.times = []; P.shown = 0; select(-1); playLoop();
  } else { refresh(); loadPlan(); }
}
async function playLoop() {
  while (P.on) {
    syncControls(); drawTimeline(); showKeyInfo();
    const pics = [loadCorrected(frameUrl(false, 0.5) + "&fmt=jpeg")];
    if (S.layout !== "corrected") pics.push(loadOriginal(frameUrl(true) + "&fmt=jpeg"));
    const ok = await Promise.all(pics);
    if (!P.on) return;
    if (!ok.every(Boolean)) { setPlaying(false); status(`playback stopped at frame ${S.frame}`, true); return; }
    const now = performance.now();
    P.times.push(now); if (P.times.length > 12) P.times.shift();
    P.shown += 1; $("fps").dataset.shown = String(P.shown);
    if (P.times.length > 1) {
      const fps = (P.times.length - 1) * 1000 / (now - P.times[0]);
      $("fps").textContent = `${fps.toFixed(1)} fps`;
    }
    if (S.frame >= lastFrame()) { setPlaying(false); return; }   // the end: stop there
    S.frame += 1;
  }
}

// -- undo / redo of key edits ---------------------------------------------------------------
// The state after each edit (keys, the dial's directions, smoothing) is kept; an edit
// that changed nothing is not one. At most HISTORY steps back.
const HISTORY = 100;
const H = { past: [], future: [], now: "" };
function snapshot() { return JSON.stringify({ keys: S.keys, dirs: S.dirs, smoothing: S.smoothing }); }
function commit() {
  const now = snapshot();
  if (now === H.now) return;
  H.past.push(H.now); if (H.past.length > HISTORY) H.past.shift();
  H.now = now; H.future = []; showHistory();
}
function restore(text) {
  const st = JSON.parse(text);
  S.keys = st.keys; S.dirs = st.dirs; S.smoothing = st.smoothing;
  $("smoothing").value = st.smoothing;
  H.now = text; select(-1); syncControls(); refresh(); showHistory();
}
function undo() { if (H.past.length) { H.future.push(H.now); restore(H.past.pop()); } }
function redo() { if (H.future.length) { H.past.push(H.now); restore(H.future.pop()); } }
function showHistory() {
  $("undo").disabled = !H.past.length; $("redo").disabled = !H.future.length;
  document.body.dataset.history = `${H.past.length}/${H.future.length}`;
}
function historyEvents() {
  H.now = snapshot(); showHistory();
  $("undo").addEventListener("click", undo);
  $("redo").addEventListener("click", redo);
  document.addEventListener("keydown", (e) => {
    if (!(e.ctrlKey || e.metaKey) || e.altKey) return;
    const t = e.target, k = e.key.toLowerCase();
    if (t && t.tagName === "INPUT" && (t.type === "number" || t.type === "text")) return;  // its own undo
    if (k === "z" && !e.shiftKey) { e.preventDefault(); undo(); }
    else if ((k === "z" && e.shiftKey) || k === "y") { e.preventDefault(); redo(); }
  });
}

// -- the plan's keys, shots and cuts --------------------------------------------------------
let planLine = null;
async function loadPlanTimeline() {
  if (!S.info.plan) return;
  try {
    const p = await api("/api/plan/timeline");
    $("usePlan").title = p.message;
    if (p.pending) { setTimeout(loadPlanTimeline, 2000); return; }
    if (!p.available) return;
    planLine = p; $("usePlan").disabled = false; drawTimeline();
  } catch (e) { status(e.message, true); }
}
function usePlan() {
  if (!planLine) return;
  S.keys = planLine.keys.map((k) => ({ time: k.time, lambda: k.lambda, directions: k.directions.map((d) => d.slice()) }));
  S.smoothing = planLine.smoothing; $("smoothing").value = planLine.smoothing;
  select(-1); commit(); refresh();
  status(`the plan's ${S.keys.length} keys (undo brings back yours)`);
}
function drawShots(g, cv) {     // shots as bands (labelled), cuts as vertical marks
  if (!planLine) return;
  const y0 = TL.top, y1 = cv.height - TL.bottom, sh = planLine.shots;
  g.font = "12px sans-serif"; g.textBaseline = "top"; g.textAlign = "left";
  sh.forEach((s, i) => {
    const x0 = tlXY(s.start, 0)[0], x1 = tlXY(i + 1 < sh.length ? sh[i + 1].start : tlEnd(), 0)[0];
    g.fillStyle = i % 2 ? "rgba(255,255,255,.07)" : "rgba(255,255,255,.02)";
    g.fillRect(x0, y0, x1 - x0, y1 - y0);
    if (s.starts_at === "content") {        // a part of a shot: a dotted mark
      g.strokeStyle = "#888"; g.setLineDash([2, 3]);
      g.beginPath(); g.moveTo(x0, y0); g.lineTo(x0, y1); g.stroke(); g.setLineDash([]);
    }
    const label = [s.label, `shot ${s.number}`, String(s.number)].find((t) => g.measureText(t).width + 8 < x1 - x0);
    if (label) { g.fillStyle = "#bbb"; g.fillText(label, x0 + 4, y0 + 2); }
  });
  g.textBaseline = "bottom";
  for (const t of planLine.cuts) {
    const x = tlXY(t, 0)[0];
    g.strokeStyle = "#f90"; g.lineWidth = 2; g.setLineDash([5, 3]);
    g.beginPath(); g.moveTo(x, y0); g.lineTo(x, y1); g.stroke(); g.setLineDash([]); g.lineWidth = 1;
    g.fillStyle = "#f90"; g.fillText("cut", x + 4, y1 - 2);
  }
}

// -- the λ dial -----------------------------------------------------------------------------
const DIAL = { r0: 22, r1: 96 };
function dialXY(deg, lam) {
  const c = $("dial").width / 2, r = DIAL.r0 + lam * (DIAL.r1 - DIAL.r0), a = deg * Math.PI / 180;
  return [c + r * Math.cos(a), c - r * Math.sin(a)];
}
function dialAt(x, y) {       // canvas point → [degrees, λ]
  const c = $("dial").width / 2, dx = x - c, dy = c - y;
  const deg = ((Math.atan2(dy, dx) * 180 / Math.PI) + 360) % 360;
  const lam = Math.min(1, Math.max(0, (Math.hypot(dx, dy) - DIAL.r0) / (DIAL.r1 - DIAL.r0)));
  return [Math.round(deg * 10) / 10, Math.round(lam * 100) / 100];
}
function editedDirs() { return S.selected >= 0 ? S.keys[S.selected].directions : S.dirs; }
function setDirs(d) {
  d.sort((a, b) => a[0] - b[0]);
  if (S.selected >= 0) S.keys[S.selected].directions = d; else S.dirs = d;
}

function drawDial() {
  const cv = $("dial"), g = cv.getContext("2d"), c = cv.width / 2;
  g.clearRect(0, 0, cv.width, cv.height);
  g.lineWidth = 1;
  for (const l of [0, 0.25, 0.5, 0.75, 1]) {   // λ circles
    g.strokeStyle = l === 0 || l === 1 ? "#777" : "#4a4a4a";
    g.beginPath(); g.arc(c, c, DIAL.r0 + l * (DIAL.r1 - DIAL.r0), 0, 2 * Math.PI); g.stroke();
  }
  g.font = "12px sans-serif"; g.textAlign = "center"; g.textBaseline = "middle";
  for (let a = 0; a < 360; a += 45) {          // directions, every 45°
    const [x0, y0] = dialXY(a, 0), [x1, y1] = dialXY(a, 1);
    g.strokeStyle = "#444"; g.beginPath(); g.moveTo(x0, y0); g.lineTo(x1, y1); g.stroke();
    const r = DIAL.r1 + 13, t = a * Math.PI / 180;
    g.fillStyle = a % 90 ? "#aaa" : "#ddd";
    g.fillText(`${a}°`, c + r * Math.cos(t), c - r * Math.sin(t));
  }
  g.fillStyle = "#ccc"; g.textAlign = "left";  // λ scale, along 67.5° (between labels)
  for (const l of [0, 0.5, 1]) {
    const [x, y] = dialXY(67.5, l); g.fillText(l === 0 ? "λ 0" : String(l), x + 2, y);
  }
  if (S.ring) {             // λ(φ) as the library interpolates it
    g.strokeStyle = "#6cf"; g.lineWidth = 2; g.beginPath();
    S.ring.forEach((l, i) => {
      const [x, y] = dialXY(i * 360 / S.ring.length, l);
      if (i) g.lineTo(x, y); else g.moveTo(x, y);
    });
    g.closePath(); g.stroke(); g.lineWidth = 1;
  }
  for (const [d, l] of editedDirs()) {
    const [x, y] = dialXY(d, l);
    g.fillStyle = "#fc6"; g.strokeStyle = "#000"; g.beginPath(); g.arc(x, y, 6, 0, 2 * Math.PI);
    g.fill(); g.stroke();
  }
  g.textAlign = "start"; g.textBaseline = "alphabetic";
}

function dialEvents() {
  const cv = $("dial");
  let drag = -1;
  const pos = (e) => { const r = cv.getBoundingClientRect(); return [e.clientX - r.left, e.clientY - r.top]; };
  const near = (x, y) => editedDirs().findIndex(([d, l]) => {
    const [px, py] = dialXY(d, l); return Math.hypot(px - x, py - y) < 9; });
  cv.addEventListener("pointerdown", (e) => {
    const [x, y] = pos(e); drag = near(x, y);
    if (drag >= 0) cv.setPointerCapture(e.pointerId);
  });
  cv.addEventListener("pointermove", (e) => {
    if (drag < 0) return;
    const d = editedDirs().slice(); d[drag] = dialAt(...pos(e));
    const moved = d[drag]; setDirs(d); drag = editedDirs().indexOf(moved);
    drawDial();
  });
  cv.addEventListener("pointerup", () => { if (drag >= 0) { drag = -1; commit(); refresh(); } });
  cv.addEventListener("dblclick", (e) => {
    const [x, y] = pos(e), i = near(x, y), d = editedDirs().slice();
    if (i >= 0) d.splice(i, 1);
    else {
      const p = dialAt(x, y);
      if (d.some(([a]) => a === p[0])) return;
      d.push(p);
    }
    setDirs(d); commit(); refresh();
  });
  $("clearDirs").addEventListener("click", () => { setDirs([]); commit(); refresh(); });
}

// -- the timeline ---------------------------------------------------------------------------
const TL = { left: 34, right: 10, top: 18, bottom: 20 };   // room for the axes' labels
function tlEnd() {
  const d = S.info.duration || 0;
  return Math.max(d, ...S.keys.map((k) => k.time), 1e-3);
}
function tlXY(t, l) {
  const cv = $("timeline");
  return [TL.left + (t / tlEnd()) * (cv.width - TL.left - TL.right),
    cv.height - TL.bottom - l * (cv.height - TL.top - TL.bottom)];
}
function tlAt(x, y) {
  const cv = $("timeline");
  const t = Math.min(tlEnd(), Math.max(0, (x - TL.left) / (cv.width - TL.left - TL.right) * tlEnd()));
  const l = Math.min(1, Math.max(0, (cv.height - TL.bottom - y) / (cv.height - TL.top - TL.bottom)));
  return [t, Math.round(l * 100) / 100];
}
// Curves told apart by colour and by dash pattern (and named in the legend).
const COLORS = ["#6cf", "#fc6", "#9e6", "#f8a", "#c9f", "#fa6", "#6fc", "#ccc"];
const DASHES = [[], [7, 4], [2, 3], [10, 3, 2, 3]];
function niceStep(span, n) {   // a 1-2-5 step giving about n ticks over span
  const raw = span / n, p = 10 ** Math.floor(Math.log10(raw)), m = raw / p;
  return p * (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10);
}

function drawTimeline() {
  const cv = $("timeline"), g = cv.getContext("2d");
  cv.width = cv.clientWidth || 600;
  g.clearRect(0, 0, cv.width, cv.height);
  drawShots(g, cv);
  g.font = "12px sans-serif"; g.lineWidth = 1;
  // λ axis
  g.textAlign = "right"; g.textBaseline = "middle";
  for (const l of [0, 0.25, 0.5, 0.75, 1]) {
    const [x0, y] = tlXY(0, l);
    g.strokeStyle = l % 0.5 ? "#333" : "#4a4a4a";
    g.beginPath(); g.moveTo(x0, y); g.lineTo(cv.width - TL.right, y); g.stroke();
    if (l % 0.5 === 0) { g.fillStyle = "#ccc"; g.fillText(String(l), x0 - 4, y); }
  }
  g.textAlign = "left"; g.fillStyle = "#ccc"; g.fillText("λ", 6, 8);
  // time axis, in seconds
  const end = tlEnd(), step = niceStep(end, Math.max(2, Math.floor(cv.width / 90)));
  g.textAlign = "center"; g.textBaseline = "top";
  for (let t = 0; t <= end + 1e-9; t += step) {
    const [x, y] = tlXY(t, 0);
    g.strokeStyle = "#666"; g.beginPath(); g.moveTo(x, y); g.lineTo(x, y + 4); g.stroke();
    g.fillStyle = "#ccc";
    g.fillText(`${+t.toFixed(6)} s`, Math.min(x, cv.width - 20), y + 5);
  }
  const legend = [];
  if (S.curve && S.keys.length) {        // λ(t) as the pipeline interpolates it
    const c = S.curve, n = Math.max(1, c.values[0].length);
    g.lineWidth = 1.5;
    for (let j = 0; j < n; j++) {
      g.strokeStyle = COLORS[j % COLORS.length]; g.setLineDash(DASHES[j % DASHES.length]);
      g.beginPath();
      c.times.forEach((t, i) => {
        const [x, y] = tlXY(t, c.values[i][j]); if (i) g.lineTo(x, y); else g.moveTo(x, y);
      });
      g.stroke();
      legend.push([c.directions.length ? `λ(t) at ${c.directions[j]}°` : "λ(t)", j]);
    }
    g.setLineDash([]); g.lineWidth = 1;
  }
  // legend, top right: each curve, then the keys and the frame shown
  g.textAlign = "left"; g.textBaseline = "middle";
  let lx = cv.width - TL.right;
  const items = legend.map(([t, j]) => ["line", t, j]).concat([["key", "key"], ["now", "frame"]]);
  if (planLine && planLine.cuts.length) items.push(["cut", "cut"]);
  for (const it of items.reverse()) {
    const w = g.measureText(it[1]).width + 26, y = 9;
    lx -= w + 10;
    if (it[0] === "line") {
      g.strokeStyle = COLORS[it[2] % COLORS.length]; g.setLineDash(DASHES[it[2] % DASHES.length]);
      g.lineWidth = 1.5; g.beginPath(); g.moveTo(lx, y); g.lineTo(lx + 20, y); g.stroke();
      g.setLineDash([]); g.lineWidth = 1;
    } else if (it[0] === "key") {
      g.fillStyle = "#fc6"; g.beginPath(); g.arc(lx + 10, y, 5, 0, 2 * Math.PI); g.fill();
    } else if (it[0] === "cut") {
      g.strokeStyle = "#f90"; g.lineWidth = 2; g.setLineDash([5, 3]);
      g.beginPath(); g.moveTo(lx + 10, 2); g.lineTo(lx + 10, 16); g.stroke(); g.setLineDash([]); g.lineWidth = 1;
    } else {
      g.strokeStyle = "#f55"; g.beginPath(); g.moveTo(lx + 10, 2); g.lineTo(lx + 10, 16); g.stroke();
    }
    g.fillStyle = "#ddd"; g.fillText(it[1], lx + 24, y);
  }
  const [px] = tlXY(seconds(S.frame), 0);
  g.strokeStyle = "#f55"; g.beginPath(); g.moveTo(px, TL.top - 2); g.lineTo(px, cv.height - TL.bottom); g.stroke();
  S.keys.forEach((k, i) => {
    const [x, y] = tlXY(k.time, k.lambda);
    g.fillStyle = i === S.selected ? "#fff" : "#fc6"; g.strokeStyle = "#000";
    g.beginPath(); g.arc(x, y, 6, 0, 2 * Math.PI); g.fill(); g.stroke();
    if (k.directions.length) { g.strokeStyle = "#6cf"; g.lineWidth = 2; g.stroke(); g.lineWidth = 1; }
  });
}

function select(i) {
  S.selected = i;
  $("delKey").disabled = i < 0;
  if (i >= 0) {
    const k = S.keys[i];
    S.frame = frameOf(k.time); S.lambda = k.lambda;
    syncControls();
  }
}

function timelineEvents() {
  const cv = $("timeline");
  let drag = -1;
  const pos = (e) => { const r = cv.getBoundingClientRect(); return [e.clientX - r.left, e.clientY - r.top]; };
  cv.addEventListener("pointerdown", (e) => {
    const [x, y] = pos(e);
    drag = S.keys.findIndex((k) => { const [kx, ky] = tlXY(k.time, k.lambda); return Math.hypot(kx - x, ky - y) < 9; });
    if (drag >= 0) { cv.setPointerCapture(e.pointerId); select(drag); }
    else { select(-1); S.frame = frameOf(tlAt(x, y)[0]); syncControls(); }
    refresh();
  });
  cv.addEventListener("pointermove", (e) => {
    if (drag < 0) return;
    const [t, l] = tlAt(...pos(e));
    const f = frameOf(t), tt = Math.round(seconds(f) * 1e6) / 1e6;
    if (S.keys.some((k, j) => j !== drag && k.time === tt)) return;
    S.keys[drag].time = tt; S.keys[drag].lambda = l; S.frame = f; S.lambda = l;
    syncControls(); drawTimeline();
  });
  cv.addEventListener("pointerup", () => { if (drag >= 0) { drag = -1; sortKeys(); commit(); refresh(); } });
  $("addKey").addEventListener("click", () => {
    const t = Math.round(seconds(S.frame) * 1e6) / 1e6;
    const i = S.keys.findIndex((k) => k.time === t);
    const key = { time: t, lambda: S.lambda, directions: editedDirs().map((d) => d.slice()) };
    if (i >= 0) S.keys[i] = key; else S.keys.push(key);
    sortKeys(key); commit(); refresh();
  });
  $("delKey").addEventListener("click", () => {
    if (S.selected < 0) return;
    S.keys.splice(S.selected, 1); select(-1); commit(); refresh();
  });
  $("smoothing").addEventListener("change", (e) => {
    S.smoothing = Math.max(0, +e.target.value || 0); commit(); refresh();
  });
}
function sortKeys(keep) {
  const k = keep || S.keys[S.selected];
  S.keys.sort((a, b) => a.time - b.time);
  select(k ? S.keys.indexOf(k) : -1);
}
function showKeyInfo() {
  const n = S.keys.length;
  $("keyInfo").textContent = !n ? "no keys: one λ for the clip" :
    S.selected >= 0 ? `key ${S.selected + 1} of ${n} at ${S.keys[S.selected].time} s (editing)` :
      `${n} keys; the frame shows λ(t)`;
}

// -- overlays -------------------------------------------------------------------------------
function fitCanvas(cv, img) {
  cv.width = img.clientWidth; cv.height = img.clientHeight;
  cv.style.width = img.clientWidth + "px"; cv.style.height = img.clientHeight + "px";
}
function drawGrid() {
  const cv = $("gridCanvas"), img = $("corrected");
  fitCanvas(cv, img);
  const g = cv.getContext("2d");
  g.clearRect(0, 0, cv.width, cv.height);
  if (!S.grid) return;
  g.lineWidth = 1;
  for (let i = 1; i < 12; i++) {
    for (const [col, off] of [["rgba(0,0,0,.6)", 1], ["rgba(255,255,255,.8)", 0]]) {
      g.strokeStyle = col; g.beginPath();
      const x = i * cv.width / 12 + off; g.moveTo(x, 0); g.lineTo(x, cv.height);
      if (i < 8) { const y = i * cv.height / 8 + off; g.moveTo(0, y); g.lineTo(cv.width, y); }
      g.stroke();
    }
  }
}
let planItems = [], planRetry = 0;
async function loadPlan() {
  planItems = [];
  if (!S.plan) { $("planMsg").textContent = ""; drawPlan(); return; }
  try {
    const p = await api("/api/plan?" + new URLSearchParams({ t: frameTime(S.frame) }));
    planItems = p.items; $("planMsg").textContent = p.message;
    if (p.pending) { clearTimeout(planRetry); planRetry = setTimeout(loadPlan, 2000); }
  } catch (e) { $("planMsg").textContent = e.message; }
  drawPlan();
}
function drawPlan() {
  const cv = $("planCanvas"), img = $("original");
  fitCanvas(cv, img);
  const g = cv.getContext("2d"), sx = cv.width / S.info.width, sy = cv.height / S.info.height;
  g.clearRect(0, 0, cv.width, cv.height);
  // Thin lines with a dark edge: they mark what was found without hiding it.
  g.font = "12px sans-serif";
  for (const it of planItems) {
    const p = it.points.map(([x, y]) => [x * sx, y * sy]);
    g.beginPath();
    if (it.kind === "box" && p.length >= 2) g.rect(p[0][0], p[0][1], p[1][0] - p[0][0], p[1][1] - p[0][1]);
    else if (it.kind === "point") p.forEach(([x, y]) => { g.moveTo(x + 3, y); g.arc(x, y, 3, 0, 2 * Math.PI); });
    else p.forEach(([x, y], i) => (i ? g.lineTo(x, y) : g.moveTo(x, y)));
    g.strokeStyle = "rgba(0,0,0,.7)"; g.lineWidth = 2.5; g.stroke();
    g.strokeStyle = "#3f3"; g.lineWidth = 1; g.stroke();
    if (it.label) {
      g.lineWidth = 3; g.strokeStyle = "rgba(0,0,0,.8)"; g.strokeText(it.label, p[0][0] + 3, p[0][1] - 4);
      g.fillStyle = "#3f3"; g.fillText(it.label, p[0][0] + 3, p[0][1] - 4);
    }
  }
  g.lineWidth = 1;
}

// -- controls -------------------------------------------------------------------------------
function syncControls() {
  $("frame").value = S.frame; $("frameNum").value = S.frame;
  $("time").textContent = `${seconds(S.frame).toFixed(3)} s`;
  $("lambda").value = S.lambda; $("lambdaOut").textContent = S.lambda.toFixed(2);
  $("lambda").disabled = S.useMu && !S.keys.length;
  $("mu").disabled = !S.useMu; $("muOut").textContent = S.mu.toFixed(2);
  $("stage").className = S.layout;
}

function setupControls() {
  const i = S.info;
  $("clip").textContent = `${i.input} — ${i.width}×${i.height}, ${i.frames} frames`;
  $("frame").max = Math.max(0, i.frames - 1); $("frameNum").max = Math.max(0, i.frames - 1);
  for (const [id, vals, cur] of [["framing", i.framings, i.framing], ["interp", i.interps, i.interp]]) {
    const sel = $(id);
    for (const v of vals) { const o = document.createElement("option"); o.value = o.textContent = v; sel.append(o); }
    sel.value = cur;
  }
  S.framing = i.framing; S.interp = i.interp;
  if (i.lambda !== null) S.lambda = i.lambda;
  S.dirs = i.directions || [];
  if (i.mu !== null && i.mu !== undefined) { S.useMu = true; S.mu = i.mu; $("useMu").checked = true; }
  S.keys = i.keys.map((k) => ({ time: k.time, lambda: k.lambda, directions: k.directions }));
  S.smoothing = i.smoothing; $("smoothing").value = i.smoothing;
  S.frame = Math.floor((i.frames || 1) / 2);
  $("saveTarget").textContent = i.save ? `→ ${i.save}` : "(start with --save FILE to save)";
  $("save").disabled = !i.save;
  $("presetTarget").textContent = i.preset ? `→ ${i.preset}` : "(start with --save-preset FILE.toml)";
  $("savePreset").disabled = !i.preset;
  if (!i.plan) $("usePlan").title = "start with --plan to use the plan's keys";
  $("planOn").disabled = !i.plan;
  if (!i.plan) $("planMsg").textContent = "start with --plan for the plan's detections";

  const onFrame = (v) => { S.frame = Math.max(0, Math.min(+$("frame").max, v | 0)); select(-1); syncControls(); refresh(); loadPlan(); };
  $("frame").addEventListener("input", (e) => onFrame(+e.target.value));
  $("frameNum").addEventListener("change", (e) => onFrame(+e.target.value));
  $("lambda").addEventListener("input", (e) => {
    S.lambda = +e.target.value;
    if (S.selected >= 0) S.keys[S.selected].lambda = S.lambda;
    syncControls(); refresh();
  });
  $("lambda").addEventListener("change", commit);   // a key's λ: one edit per gesture
  $("useMu").addEventListener("change", (e) => { S.useMu = e.target.checked; syncControls(); refresh(); });
  $("mu").addEventListener("input", (e) => { S.mu = +e.target.value; syncControls(); refresh(); });
  $("framing").addEventListener("change", (e) => { S.framing = e.target.value; refresh(); });
  $("interp").addEventListener("change", (e) => { S.interp = e.target.value; refresh(); });
  $("layout").addEventListener("change", (e) => { S.layout = e.target.value; syncControls(); refresh(); });
  $("fullres").addEventListener("change", (e) => { S.fullres = e.target.checked; refresh(); });
  $("heat").addEventListener("change", (e) => { S.heat = e.target.value; refresh(); });
  $("gridLines").addEventListener("change", (e) => { S.grid = e.target.checked; drawGrid(); });
  $("planOn").addEventListener("change", (e) => { S.plan = e.target.checked; loadPlan(); });
  $("split").addEventListener("input", (e) => {
    $("origBox").style.clipPath = `inset(0 ${100 - e.target.value}% 0 0)`;
  });
  $("save").addEventListener("click", async () => {
    try {
      const r = await api("/api/save", { keys: S.keys, smoothing: S.smoothing });
      status(`saved ${r.keys} keys to ${r.saved}`);
      $("save").dataset.saved = r.saved;
    } catch (e) { status(e.message, true); }
  });
  $("savePreset").addEventListener("click", async () => {
    const body = lambdaParams();
    if (body.keys) body.keys = S.keys;
    try {
      const r = await api("/api/preset", body);
      status(`saved the preset (${r.lambda}) to ${r.saved}`);
      $("savePreset").dataset.saved = r.saved;
    } catch (e) { status(e.message, true); }
  });
  $("play").addEventListener("click", () => setPlaying(!P.on));
  $("usePlan").addEventListener("click", usePlan);
  $("copy").addEventListener("click", () => {
    const t = $("command").textContent;
    if (navigator.clipboard) navigator.clipboard.writeText(t).then(() => status("copied"), () => {});
  });
  window.addEventListener("resize", () => { layoutPictures(); drawTimeline(); refresh(); });
}

async function main() {
  if (location.search.includes("token=")) history.replaceState(null, "", "/");  // keep it out of sight
  loadCorrected = loader($("corrected"));
  loadOriginal = loader($("original"));
  try { S.info = await api("/api/info"); } catch (e) { status(e.message, true); return; }
  setupControls(); dialEvents(); timelineEvents(); historyEvents(); syncControls(); refresh();
  loadPlanTimeline();
  document.body.dataset.ready = "1";
}
main();

// The stroke-drawing page of `plausible annotate`: plain JavaScript, no external code.
// Image coordinates follow FORMATS.md: pixel centres at integers, (u, v) = (column, row).
"use strict";

const TOKEN = document.body.dataset.token;
const COLORS = ["#ff3b30", "#34c759", "#0a84ff", "#ff9f0a", "#bf5af2", "#64d2ff", "#ffd60a", "#ff375f"];
const SYMMETRY_COLOR = "#ffffff";
const ERASE_RADIUS_PX = 8; // screen pixels around a stroke that an erase click hits

const state = {
  images: [],
  key: null, // {scene_id, im_id}
  annotations: [], // [{annotation_id, obj_id, strokes: [{kind, points: [[u, v]]}]}]
  current: 0, // index of the object being drawn
  tool: "geometric",
  undo: [],
  dirty: false,
  showDepth: false,
  img: { rgb: null, depth: null },
  view: { scale: 1, x: 0, y: 0 }, // screen = (u + 0.5) * scale + x
  fitted: true, // the view follows the canvas size until the user zooms or pans
  drawing: null, // the stroke being drawn
  panning: null,
  spaceDown: false,
  previews: {}, // annotation_id -> the last extract's answer for it (dropped when its strokes change)
  busy: false,
};

const $ = (id) => document.getElementById(id);
const canvas = $("canvas");
const ctx = canvas.getContext("2d");

function api(path, options = {}) {
  const headers = Object.assign({ "X-Token": TOKEN }, options.headers || {});
  return fetch(path, Object.assign({}, options, { headers }));
}
const withToken = (url) => url + (url.includes("?") ? "&" : "?") + "token=" + encodeURIComponent(TOKEN);

function say(text, kind = "") {
  const m = $("message");
  m.textContent = text;
  m.className = kind;
}

// ------------------------------------------------------------------ coordinates
function toImage(clientX, clientY) {
  const r = canvas.getBoundingClientRect();
  const v = state.view;
  return [(clientX - r.left - v.x) / v.scale - 0.5, (clientY - r.top - v.y) / v.scale - 0.5];
}
function toScreen(u, v) {
  const w = state.view;
  return [(u + 0.5) * w.scale + w.x, (v + 0.5) * w.scale + w.y];
}
// For tests and tools: the client (viewport) position of image point (u, v).
function imageToClient(u, v) {
  const r = canvas.getBoundingClientRect();
  const [x, y] = toScreen(u, v);
  return [x + r.left, y + r.top];
}

function fit() {
  const img = state.img.rgb;
  if (!img) return;
  const W = canvas.clientWidth, H = canvas.clientHeight;
  const s = Math.min(W / img.naturalWidth, H / img.naturalHeight);
  state.view = { scale: s, x: (W - img.naturalWidth * s) / 2, y: (H - img.naturalHeight * s) / 2 };
  state.fitted = true;
  draw();
}

function zoomAt(clientX, clientY, factor) {
  const r = canvas.getBoundingClientRect();
  const px = clientX - r.left, py = clientY - r.top;
  const v = state.view;
  const s = Math.min(Math.max(v.scale * factor, 0.1), 40);
  v.x = px - (px - v.x) * (s / v.scale);
  v.y = py - (py - v.y) * (s / v.scale);
  v.scale = s;
  state.fitted = false;
  draw();
}

// ------------------------------------------------------------------ drawing
function resize() {
  const dpr = window.devicePixelRatio || 1;
  canvas.width = Math.round(canvas.clientWidth * dpr);
  canvas.height = Math.round(canvas.clientHeight * dpr);
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  if (state.fitted) fit();
  draw();
}

function strokePath(points) {
  ctx.beginPath();
  points.forEach(([u, v], i) => {
    const [x, y] = toScreen(u, v);
    if (i === 0) ctx.moveTo(x, y);
    else ctx.lineTo(x, y);
  });
}

function drawStroke(stroke, color, current) {
  if (stroke.points.length === 0) return;
  ctx.save();
  ctx.lineJoin = ctx.lineCap = "round";
  ctx.lineWidth = current ? 2.5 : 1.5;
  ctx.globalAlpha = current ? 1 : 0.55;
  if (stroke.kind === "symmetry") {
    ctx.setLineDash([8, 5]);
    ctx.strokeStyle = "#000";
    ctx.lineWidth += 2;
    strokePath(stroke.points);
    ctx.stroke();
    ctx.strokeStyle = SYMMETRY_COLOR;
    ctx.lineWidth -= 2;
  } else {
    ctx.strokeStyle = color;
  }
  strokePath(stroke.points);
  ctx.stroke();
  ctx.restore();
}

function draw() {
  const W = canvas.clientWidth, H = canvas.clientHeight;
  ctx.clearRect(0, 0, W, H);
  const img = state.showDepth ? state.img.depth : state.img.rgb;
  const v = state.view;
  if (img && img.complete && img.naturalWidth) {
    ctx.imageSmoothingEnabled = v.scale < 2; // full resolution: see the pixels when zoomed in
    ctx.drawImage(img, v.x, v.y, img.naturalWidth * v.scale, img.naturalHeight * v.scale);
  }
  const p = currentPreview();
  if (p && p.points_uv) {
    ctx.fillStyle = "rgba(255, 230, 0, 0.55)";
    const r = Math.max(1, Math.min(3, v.scale));
    for (const [u, vv] of p.points_uv) {
      const [x, y] = toScreen(u, vv);
      ctx.fillRect(x - r / 2, y - r / 2, r, r);
    }
  }
  state.annotations.forEach((a, i) => {
    for (const s of a.strokes) drawStroke(s, COLORS[i % COLORS.length], i === state.current);
  });
  if (state.drawing) drawStroke(state.drawing, COLORS[state.current % COLORS.length], true);
}

// ------------------------------------------------------------------ edits
function snapshot() {
  state.undo.push(JSON.stringify({ annotations: state.annotations, current: state.current }));
  if (state.undo.length > 200) state.undo.shift();
}
function changed() {
  state.dirty = true;
  for (const id of Object.keys(state.previews)) {
    const a = state.annotations.find((x) => x.annotation_id === id);
    if (!a || JSON.stringify(a.strokes) !== state.previews[id].strokes) delete state.previews[id];
  }
  renderObjects();
  renderPreview();
  draw();
}
function currentPreview() {
  const a = state.annotations[state.current];
  return a ? state.previews[a.annotation_id] : undefined;
}
function undo() {
  const s = state.undo.pop();
  if (!s) return say("nothing to undo");
  const o = JSON.parse(s);
  state.annotations = o.annotations;
  state.current = o.current;
  changed();
}

function newId() {
  const prefix = `${String(state.key.scene_id).padStart(6, "0")}_${String(state.key.im_id).padStart(6, "0")}_`;
  const used = new Set(state.annotations.map((a) => a.annotation_id));
  for (let n = 0; ; n++) {
    const id = prefix + String(n).padStart(2, "0");
    if (!used.has(id)) return id;
  }
}

function currentAnnotation(create) {
  if (!state.annotations[state.current] && create) {
    state.annotations.push({ annotation_id: newId(), obj_id: null, strokes: [] });
    state.current = state.annotations.length - 1;
  }
  return state.annotations[state.current];
}

function nextObject() {
  const a = state.annotations[state.current];
  if (a && a.strokes.length === 0) return say("the current object has no strokes yet");
  snapshot();
  state.annotations.push({ annotation_id: newId(), obj_id: null, strokes: [] });
  state.current = state.annotations.length - 1;
  changed();
  say(`object ${state.annotations[state.current].annotation_id}: draw its strokes`);
}

function distToSegment(px, py, [ax, ay], [bx, by]) {
  const dx = bx - ax, dy = by - ay;
  const t = dx || dy ? Math.max(0, Math.min(1, ((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy))) : 0;
  return Math.hypot(px - ax - t * dx, py - ay - t * dy);
}

function eraseAt(clientX, clientY) {
  const a = state.annotations[state.current];
  if (!a) return;
  const r = canvas.getBoundingClientRect();
  const px = clientX - r.left, py = clientY - r.top;
  let best = -1, bestD = ERASE_RADIUS_PX;
  a.strokes.forEach((s, i) => {
    const pts = s.points.map(([u, v]) => toScreen(u, v));
    for (let k = 0; k < pts.length; k++) {
      const d = distToSegment(px, py, pts[k], pts[Math.min(k + 1, pts.length - 1)]);
      if (d < bestD) { bestD = d; best = i; }
    }
  });
  if (best < 0) return say("no stroke of the current object there");
  snapshot();
  a.strokes.splice(best, 1);
  changed();
}

// ------------------------------------------------------------------ pointer
canvas.addEventListener("contextmenu", (e) => e.preventDefault());
canvas.addEventListener("pointerdown", (e) => {
  if (!state.key) return;
  canvas.setPointerCapture(e.pointerId);
  if (e.button === 2 || e.button === 1 || state.tool === "pan" || state.spaceDown) {
    state.panning = { x: e.clientX, y: e.clientY };
    return;
  }
  if (e.button !== 0) return;
  if (state.tool === "erase") return eraseAt(e.clientX, e.clientY);
  state.drawing = { kind: state.tool, points: [toImage(e.clientX, e.clientY)] };
  draw();
});
canvas.addEventListener("pointermove", (e) => {
  if (state.panning) {
    state.view.x += e.clientX - state.panning.x;
    state.view.y += e.clientY - state.panning.y;
    state.panning = { x: e.clientX, y: e.clientY };
    state.fitted = false;
    return draw();
  }
  if (!state.drawing) return;
  const events = e.getCoalescedEvents ? e.getCoalescedEvents() : [e];
  for (const ev of events.length ? events : [e]) state.drawing.points.push(toImage(ev.clientX, ev.clientY));
  draw();
});
function endStroke() {
  state.panning = null;
  const s = state.drawing;
  state.drawing = null;
  if (!s) return;
  if (s.points.length < 2) return draw();
  snapshot();
  const a = currentAnnotation(true);
  a.strokes.push({ kind: s.kind, points: s.points.map(([u, v]) => [round2(u), round2(v)]) });
  changed();
  say(`${s.kind} stroke of ${s.points.length} points added to ${a.annotation_id}`);
}
const round2 = (x) => Math.round(x * 100) / 100;
canvas.addEventListener("pointerup", endStroke);
canvas.addEventListener("pointercancel", endStroke);
canvas.addEventListener("wheel", (e) => {
  e.preventDefault();
  zoomAt(e.clientX, e.clientY, Math.exp(-e.deltaY * 0.0015));
}, { passive: false });

// ------------------------------------------------------------------ panels
function setTool(t) {
  state.tool = t;
  document.querySelectorAll("[data-tool]").forEach((b) => b.classList.toggle("active", b.dataset.tool === t));
  canvas.style.cursor = t === "pan" ? "grab" : t === "erase" ? "not-allowed" : "crosshair";
}

function renderImages() {
  const ul = $("image-list");
  ul.innerHTML = "";
  for (const im of state.images) {
    const li = document.createElement("li");
    const here = state.key && im.scene_id === state.key.scene_id && im.im_id === state.key.im_id;
    li.className = here ? "current" : "";
    li.dataset.scene = im.scene_id;
    li.dataset.im = im.im_id;
    li.innerHTML = `<span>${im.scene_id} / ${im.im_id}</span><span class="count">${im.n < 0 ? "unreadable" : im.n}</span>`;
    li.title = `scene ${im.scene_id}, image ${im.im_id}: ${im.n} annotation(s)`;
    li.onclick = () => openImage(im);
    ul.appendChild(li);
  }
}

function renderObjects() {
  const ul = $("object-list");
  ul.innerHTML = "";
  state.annotations.forEach((a, i) => {
    const li = document.createElement("li");
    li.className = i === state.current ? "current" : "";
    const g = a.strokes.filter((s) => s.kind === "geometric").length;
    const sy = a.strokes.length - g;
    li.innerHTML = `<span><span class="swatch" style="background:${COLORS[i % COLORS.length]}"></span>` +
      `${a.annotation_id}</span><span class="count">${g} geo · ${sy} sym</span>`;
    li.onclick = () => { state.current = i; renderObjects(); renderPreview(); draw(); };
    ul.appendChild(li);
  });
  $("status").textContent = state.dirty ? "unsaved changes" : "saved";
  $("status").style.color = state.dirty ? "#b35c00" : "#1e6b2e";
}

function fmt(v) { return v.map((x) => x.toFixed(1)).join(" × "); }

function renderPreview() {
  const box = $("preview");
  const p = currentPreview();
  if (!p) {
    box.innerHTML = '<p class="small">Draw around an object, then Extract (X).</p>';
    return;
  }
  if (p.status !== "ok") {
    box.innerHTML = `<p class="failure" id="failure-code"></p><p id="failure-reason"></p>`;
    $("failure-code").textContent = `failed: ${p.failure}`;
    $("failure-reason").textContent = p.reason;
    return;
  }
  const views = ["camera", "side", "top"].map((k) =>
    `<figure><img class="mesh-view" data-view="${k}" src="${p.views[k]}" alt="mesh from ${k}"><figcaption>${k}</figcaption></figure>`).join("");
  const planes = p.planes.length
    ? p.planes.map((q) => `n = (${q.normal.join(", ")}), d = ${q.offset_mm} mm${q.straight ? " (straight)" : ""}`).join("<br>")
    : "none";
  box.innerHTML = `<div class="views" id="mesh-views">${views}</div>
    <table class="props" id="mesh-props">
      <tr><td>object</td><td>${p.annotation_id}</td></tr>
      <tr><td>size (box)</td><td id="prop-size">${fmt(p.bbox_size_mm)} mm</td></tr>
      <tr><td>size (oriented)</td><td>${fmt(p.obb_size_mm)} mm</td></tr>
      <tr><td>volume</td><td id="prop-volume">${p.volume_cm3} cm³ (${p.mass_kg} kg)</td></tr>
      <tr><td>symmetry planes</td><td id="prop-planes">${planes}${p.n_planes_rejected ? `<br>${p.n_planes_rejected} rejected` : ""}</td></tr>
      <tr><td>mesh</td><td>${p.mesh_method}, ${p.n_vertices} vertices, ${p.watertight ? "watertight" : "open"}</td></tr>
      <tr><td>points</td><td>${p.n_points} (${p.points_uv.length} selected shown)</td></tr>
      ${p.warnings.length ? `<tr><td>warnings</td><td>${p.warnings.join("<br>")}</td></tr>` : ""}
      <tr><td>time</td><td>${p.wall_time_s} s</td></tr>
    </table>`;
  box.querySelectorAll("img.mesh-view").forEach((i) => (i.onclick = () => showLarge(i.src)));
}

function showLarge(src) {
  const o = $("enlarged");
  o.querySelector("img").src = src;
  o.hidden = false;
}
$("enlarged").onclick = () => ($("enlarged").hidden = true);

// ------------------------------------------------------------------ server
function fileBody() {
  return JSON.stringify({
    scene_id: state.key.scene_id,
    im_id: state.key.im_id,
    annotations: state.annotations.filter((a) => a.strokes.length).map((a) => {
      const o = { annotation_id: a.annotation_id, strokes: a.strokes };
      if (a.obj_id !== null && a.obj_id !== undefined) o.obj_id = a.obj_id;
      return o;
    }),
  });
}

async function errorText(r) {
  try { return (await r.json()).error || r.statusText; } catch (e) { return `${r.status} ${r.statusText}`; }
}

function setBusy(b) {
  state.busy = b;
  $("extract").disabled = b;
  $("save").disabled = b;
}

async function save() {
  if (!state.key || state.busy) return;
  setBusy(true);
  say("saving…");
  try {
    const r = await api(`api/strokes/${state.key.scene_id}/${state.key.im_id}`, {
      method: "PUT", headers: { "Content-Type": "application/json" }, body: fileBody(),
    });
    if (!r.ok) return say(await errorText(r), "error");
    const j = await r.json();
    state.annotations = state.annotations.filter((a) => a.strokes.length);
    state.current = Math.min(state.current, Math.max(0, state.annotations.length - 1));
    state.dirty = false;
    const im = state.images.find((i) => i.scene_id === state.key.scene_id && i.im_id === state.key.im_id);
    if (im) im.n = j.n_annotations;
    renderImages();
    renderObjects();
    say(`saved ${j.n_annotations} annotation(s) to ${j.saved}`, "ok");
  } catch (e) {
    say(`not saved: ${e}`, "error");
  } finally {
    setBusy(false);
  }
}

async function extract() {
  if (!state.key || state.busy) return;
  const a = state.annotations[state.current];
  if (!a || !a.strokes.length) return say("draw the object's strokes first", "error");
  const kept = state.annotations.filter((x) => x.strokes.length);
  const index = kept.indexOf(a);
  setBusy(true);
  say(`extracting ${a.annotation_id}…`);
  try {
    const r = await api(`api/extract/${state.key.scene_id}/${state.key.im_id}?index=${index}`, {
      method: "POST", headers: { "Content-Type": "application/json" }, body: fileBody(),
    });
    if (!r.ok) return say(await errorText(r), "error");
    const p = await r.json();
    p.strokes = JSON.stringify(a.strokes);
    state.previews[a.annotation_id] = p;
    renderPreview();
    draw();
    if (p.status === "ok") say(`${a.annotation_id}: mesh of ${fmt(p.bbox_size_mm)} mm, ${p.volume_cm3} cm³`, "ok");
    else say(`${a.annotation_id} failed: ${p.failure}: ${p.reason}`, "error");
  } catch (e) {
    say(`extract failed: ${e}`, "error");
  } finally {
    setBusy(false);
  }
}

function loadImage(url) {
  return new Promise((resolve, reject) => {
    const img = new Image();
    img.onload = () => resolve(img);
    img.onerror = () => reject(new Error(`cannot load ${url}`));
    img.src = withToken(url);
  });
}

async function openImage(im) {
  if (state.dirty && !window.confirm("Discard the unsaved strokes of this image?")) return;
  state.key = { scene_id: im.scene_id, im_id: im.im_id };
  state.previews = {};
  state.undo = [];
  state.img = { rgb: null, depth: null };
  renderImages();
  say(`loading scene ${im.scene_id} image ${im.im_id}…`);
  try {
    const [rgb, r] = await Promise.all([
      loadImage(`api/file/${im.rgb}`),
      api(`api/strokes/${im.scene_id}/${im.im_id}`),
    ]);
    if (!r.ok) throw new Error(await errorText(r));
    const f = await r.json();
    state.img.rgb = rgb;
    state.annotations = f.annotations;
    state.current = Math.max(0, f.annotations.length - 1);
    state.dirty = false;
    renderObjects();
    renderPreview();
    fit();
    const where = f.source ? ` (from the ${f.source}'s strokes/)` : "";
    if (f.problems.length) say(`entries that cannot be edited (saving drops them): ${f.problems.join("; ")}`, "error");
    else say(`scene ${im.scene_id} image ${im.im_id}: ${f.annotations.length} annotation(s)${where}`);
    document.body.dataset.loaded = `${im.scene_id}/${im.im_id}`;
  } catch (e) {
    say(String(e), "error");
  }
  renderPreview();
}

async function toggleDepth() {
  if (!state.key) return;
  state.showDepth = !state.showDepth;
  $("toggle-depth").classList.toggle("active", state.showDepth);
  if (state.showDepth && !state.img.depth) {
    try {
      state.img.depth = await loadImage(`api/depth/${state.key.scene_id}/${state.key.im_id}.png`);
    } catch (e) {
      state.showDepth = false;
      say(String(e), "error");
    }
  }
  draw();
}

function step(delta) {
  if (!state.key) return;
  const i = state.images.findIndex((m) => m.scene_id === state.key.scene_id && m.im_id === state.key.im_id);
  const j = i + delta;
  if (j >= 0 && j < state.images.length) openImage(state.images[j]);
}

// ------------------------------------------------------------------ keys
window.addEventListener("keydown", (e) => {
  if (e.target.tagName === "INPUT") return;
  const k = e.key.toLowerCase();
  if ((e.ctrlKey || e.metaKey) && k === "s") { e.preventDefault(); return save(); }
  if ((e.ctrlKey || e.metaKey) && k === "z") { e.preventDefault(); return undo(); }
  if (e.ctrlKey || e.metaKey || e.altKey) return;
  if (k === " ") { state.spaceDown = true; e.preventDefault(); return; }
  if (k === "escape") { $("enlarged").hidden = true; return; }
  const actions = {
    g: () => setTool("geometric"), s: () => setTool("symmetry"), e: () => setTool("erase"),
    p: () => setTool("pan"), u: undo, n: nextObject, d: toggleDepth, f: fit, x: extract,
    "[": () => step(-1), "]": () => step(1),
    tab: () => { if (state.annotations.length) { state.current = (state.current + 1) % state.annotations.length; renderObjects(); renderPreview(); draw(); } },
  };
  if (actions[k]) { e.preventDefault(); actions[k](); }
});
window.addEventListener("keyup", (e) => { if (e.key === " ") state.spaceDown = false; });
window.addEventListener("beforeunload", (e) => { if (state.dirty) { e.preventDefault(); e.returnValue = ""; } });
new ResizeObserver(resize).observe(canvas);

document.querySelectorAll("[data-tool]").forEach((b) => (b.onclick = () => setTool(b.dataset.tool)));
$("undo").onclick = undo;
$("next-object").onclick = nextObject;
$("toggle-depth").onclick = toggleDepth;
$("fit").onclick = fit;
$("extract").onclick = extract;
$("save").onclick = save;

async function start() {
  setTool("geometric");
  resize();
  const r = await api("api/images");
  if (!r.ok) return say(await errorText(r), "error");
  const j = await r.json();
  state.images = j.images;
  $("dataset-name").textContent = j.dataset;
  $("save-root").textContent = `saves to ${j.strokes_file_root}/strokes/`;
  renderImages();
  if (state.images.length) await openImage(state.images[0]);
  else say("the dataset has no images", "error");
}

window.annotator = { state, imageToClient, toImage, fit, save, extract, nextObject, setTool };
start();

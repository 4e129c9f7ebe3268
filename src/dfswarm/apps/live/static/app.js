// dfswarm live: draws the frames the server streams and sends the person's edits to its API.
// Plain JavaScript, no build step. Frame layout: see dfswarm/apps/live/frames.py.
"use strict";

const token = new URLSearchParams(location.search).get("token") || "";
const field = document.getElementById("field");
const ctx = field.getContext("2d");
const chart = document.getElementById("chart");
const cctx = chart.getContext("2d");
const $ = (id) => document.getElementById(id);
const MODE_COLOURS = { "-1": "#999", 0: "#1b9e55", 1: "#e07b00", 2: "#b0b", 3: "#555" };
const TASK_COLOURS = ["#1f77b4", "#d62728", "#9467bd", "#8c564b", "#17becf"];
const TRAIL = 40;

let state = null;          // GET /api/state
let frame = null;          // the last decoded frame
let stateVersion = -1;
let fetching = false;
const trails = [];         // per agent: [[x, y], ...]
const history = [];        // [time, cost, [task costs]]
const selected = new Set();
const heat = document.createElement("canvas");

// ------------------------------------------------------------------ API
async function api(path, body) {
  const opts = { headers: { "X-DFSwarm-Token": token } };
  if (body !== undefined) {
    opts.method = "POST";
    opts.headers["Content-Type"] = "application/json";
    opts.body = JSON.stringify(body);
  }
  const r = await fetch(path, opts);
  const data = await r.json().catch(() => ({}));
  $("message").textContent = r.ok ? "" : (data.error || r.statusText);
  return r.ok ? data : null;
}

async function refreshState() {
  if (fetching) return;
  fetching = true;
  try {
    const s = await api("/api/state");
    if (s) { state = s; stateVersion = s.version; showState(); }
  } finally { fetching = false; }
}

// ------------------------------------------------------------------ frames
function decode(buf) {
  const v = new DataView(buf);
  const f = {
    tasks: v.getUint16(6, true), seq: v.getUint32(8, true), version: v.getUint32(12, true),
    step: v.getUint32(16, true), time: v.getFloat64(20, true), cost: v.getFloat64(28, true),
    n: v.getUint32(36, true), w: v.getUint32(40, true), mw: v.getUint16(44, true),
    mh: v.getUint16(46, true), dmax: v.getFloat32(48, true), emax: v.getFloat32(52, true),
    running: (v.getUint8(56) & 1) === 1,
  };
  let o = 60;
  f.taskCost = [];
  for (let k = 0; k < f.tasks; k++, o += 8) f.taskCost.push(v.getFloat64(o, true));
  f.agents = [];
  for (let i = 0; i < f.n; i++, o += 16) {
    f.agents.push({ x: v.getFloat32(o, true), y: v.getFloat32(o + 4, true),
      heading: v.getFloat32(o + 8, true), status: v.getInt8(o + 12), mode: v.getInt8(o + 13),
      group: v.getUint16(o + 14, true) });
  }
  f.targets = [];
  for (let i = 0; i < f.w; i++, o += 12) {
    f.targets.push({ x: v.getFloat32(o, true), y: v.getFloat32(o + 4, true), task: v.getUint16(o + 8, true) });
  }
  f.dstar = new Uint8Array(buf, o, f.mw * f.mh);
  f.error = new Uint8Array(buf, o + f.mw * f.mh, f.mw * f.mh);
  o += 2 * f.mw * f.mh;
  f.alt = null;  // altitude missions (flags bit 1): per agent z and its footprint's ground support
  if (v.getUint8(56) & 2) {
    f.alt = [];
    for (let i = 0; i < f.n; i++, o += 8) f.alt.push({ z: v.getFloat32(o, true), ground: v.getFloat32(o + 4, true) });
  }
  return f;
}

function onFrame(f) {
  frame = f;
  f.agents.forEach((a, i) => {
    if (!trails[i]) trails[i] = [];
    if (a.status === 1) {
      const t = trails[i];
      const last = t[t.length - 1];
      if (!last || last[0] !== a.x || last[1] !== a.y) t.push([a.x, a.y]);
      if (t.length > TRAIL) t.shift();
    }
  });
  trails.length = f.n;
  const h = history[history.length - 1];
  if (!h || h[0] !== f.time) history.push([f.time, f.cost, f.taskCost]);
  if (h && f.time < h[0]) history.length = 0;
  if (history.length > 1200) history.splice(0, history.length - 1200);
  if (f.version !== stateVersion || !state || state.agents.count !== f.n) refreshState();
  draw();
  drawChart();
}

function connect() {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  const ws = new WebSocket(`${proto}//${location.host}/ws?token=${encodeURIComponent(token)}`);
  ws.binaryType = "arraybuffer";
  ws.onmessage = (ev) => onFrame(decode(ev.data));
  ws.onclose = () => { $("status").textContent = "disconnected: retrying…"; setTimeout(connect, 1000); };
}

// ------------------------------------------------------------------ drawing
// The domain is drawn in a plot box inside the canvas (equal scale on both axes), with axes
// around it: ticks in domain units on the left and at the bottom.
const MARGIN = { left: 52, right: 10, top: 10, bottom: 40 };
function plotBox() {
  const [[x0, x1], [y0, y1]] = state.domain.bounds;
  const aw = field.width - MARGIN.left - MARGIN.right, ah = field.height - MARGIN.top - MARGIN.bottom;
  const k = Math.min(aw / (x1 - x0), ah / (y1 - y0));
  const w = k * (x1 - x0), h = k * (y1 - y0);
  return { left: MARGIN.left + (aw - w) / 2, top: MARGIN.top + (ah - h) / 2, w, h, k };
}
function toPx(x, y) {
  const [[x0], [, y1]] = state.domain.bounds;
  const b = plotBox();
  return [b.left + (x - x0) * b.k, b.top + (y1 - y) * b.k];
}
function toWorld(px, py) {
  const [[x0], [, y1]] = state.domain.bounds;
  const b = plotBox();
  return [x0 + (px - b.left) / b.k, y1 - (py - b.top) / b.k];
}
function scale() { return plotBox().k; }  // canvas pixels per domain unit
function niceStep(span, count) {  // 1, 2 or 5 times a power of ten, about span / count
  const raw = span / Math.max(count, 1), p = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 5, 10].map((m) => m * p).find((v) => v >= raw) || 10 * p;
}
function ticks(lo, hi, count) {
  const step = niceStep(hi - lo, count), out = [];
  for (let v = Math.ceil(lo / step - 1e-9) * step; v <= hi + 1e-9 * step; v += step) out.push(Math.abs(v) < 1e-12 * step ? 0 : v);
  return out;
}
function label(v) { return Math.abs(v) >= 1e4 || (Math.abs(v) < 1e-3 && v !== 0) ? v.toExponential(1) : String(+v.toPrecision(6)); }

function drawAxes() {
  const [[x0, x1], [y0, y1]] = state.domain.bounds;
  const b = plotBox();
  ctx.fillStyle = "#fff";  // the margins: a white frame around the plot box
  ctx.fillRect(0, 0, field.width, b.top); ctx.fillRect(0, b.top + b.h, field.width, field.height);
  ctx.fillRect(0, 0, b.left, field.height); ctx.fillRect(b.left + b.w, 0, field.width, field.height);
  ctx.strokeStyle = "#444"; ctx.lineWidth = 1; ctx.strokeRect(b.left, b.top, b.w, b.h);
  ctx.fillStyle = "#222"; ctx.font = "11px system-ui, sans-serif";
  ctx.textAlign = "center"; ctx.textBaseline = "top";
  for (const v of ticks(x0, x1, 6)) {
    const [px] = toPx(v, y0);
    ctx.beginPath(); ctx.moveTo(px, b.top + b.h); ctx.lineTo(px, b.top + b.h + 4); ctx.stroke();
    ctx.fillText(label(v), px, b.top + b.h + 6);
  }
  ctx.fillText("x [domain units]", b.left + b.w / 2, b.top + b.h + 22);
  ctx.textAlign = "right"; ctx.textBaseline = "middle";
  for (const v of ticks(y0, y1, 6)) {
    const [, py] = toPx(x0, v);
    ctx.beginPath(); ctx.moveTo(b.left - 4, py); ctx.lineTo(b.left, py); ctx.stroke();
    ctx.fillText(label(v), b.left - 6, py);
  }
  ctx.save(); ctx.translate(12, b.top + b.h / 2); ctx.rotate(-Math.PI / 2);
  ctx.textAlign = "center"; ctx.fillText("y [domain units]", 0, 0); ctx.restore();
  // a scale bar in the plot's lower left corner: about a fifth of its width, a round length
  const len = niceStep((x1 - x0) / 5, 1), px = len * b.k;
  const sx = b.left + 12, sy = b.top + b.h - 14;
  ctx.fillStyle = "rgba(255,255,255,0.8)"; ctx.fillRect(sx - 6, sy - 16, px + 12, 24);
  ctx.strokeStyle = "#111"; ctx.lineWidth = 2;
  ctx.beginPath(); ctx.moveTo(sx, sy - 4); ctx.lineTo(sx, sy); ctx.lineTo(sx + px, sy); ctx.lineTo(sx + px, sy - 4); ctx.stroke();
  ctx.lineWidth = 1; ctx.fillStyle = "#111"; ctx.textAlign = "center"; ctx.textBaseline = "bottom";
  ctx.fillText(`${label(len)} unit${len === 1 ? "" : "s"}`, sx + px / 2, sy - 3);
  ctx.textAlign = "start"; ctx.textBaseline = "alphabetic";
}

// the heat map's colours: D* as blue over white, max(0, E) as orange over that
function heatColour(a, b) {
  const blue = [255 - a * 195, 255 - a * 135, 255 - a * 35];
  return [blue[0] * (1 - b) + 235 * b, blue[1] * (1 - b) + 110 * b, blue[2] * (1 - b) + 20 * b];
}
function showLegend(f) {  // the colour scales beside the field, in the frame's values
  const top = Math.max(f.dmax, f.emax, 1e-12);
  const ramp = (which) => {
    const stops = [0, 0.25, 0.5, 0.75, 1].map((q) => {
      const c = which === "d" ? heatColour(0.75 * q, 0) : heatColour(0, 0.85 * q);
      return `rgb(${c.map(Math.round).join(",")}) ${100 * q}%`;
    });
    return `linear-gradient(to right, ${stops.join(", ")})`;
  };
  $("legend-dstar").style.background = ramp("d");
  $("legend-error").style.background = ramp("e");
  for (const id of ["legend-dstar-max", "legend-error-max"]) $(id).textContent = top.toPrecision(3);
}

function draw() {
  if (!frame || !state) return;
  const f = frame;
  // heat map: D* as blue over white, max(0, E) as orange over that, on one colour scale
  heat.width = f.mw; heat.height = f.mh;
  const hctx = heat.getContext("2d");
  const img = hctx.createImageData(f.mw, f.mh);
  const top = Math.max(f.dmax, f.emax, 1e-12);
  const ds = f.dmax / top, es = f.emax / top;
  for (let p = 0; p < f.mw * f.mh; p++) {
    const c = heatColour(0.75 * Math.min(1, (f.dstar[p] / 255) * ds), 0.85 * Math.min(1, (f.error[p] / 255) * es));
    img.data[4 * p] = c[0]; img.data[4 * p + 1] = c[1]; img.data[4 * p + 2] = c[2];
    img.data[4 * p + 3] = 255;
  }
  hctx.putImageData(img, 0, 0);
  ctx.imageSmoothingEnabled = true;
  const box = plotBox();
  ctx.save();
  ctx.beginPath(); ctx.rect(box.left, box.top, box.w, box.h); ctx.clip();  // agents stay inside
  ctx.drawImage(heat, box.left, box.top, box.w, box.h);
  const s = scale();
  // keep-out zones and the communication graph, when the mission has them
  ctx.fillStyle = "rgba(80,80,80,0.35)";
  for (const z of state.keep_out || []) {
    ctx.beginPath();
    if (z.shape === "disk") { const [px, py] = toPx(...z.center); ctx.arc(px, py, z.radius * s, 0, 2 * Math.PI); }
    else if (z.vertices) z.vertices.forEach((v, i) => { const [px, py] = toPx(...v); i ? ctx.lineTo(px, py) : ctx.moveTo(px, py); });
    ctx.fill();
  }
  if (state.comm_radius) {
    ctx.strokeStyle = "rgba(0,0,0,0.15)";
    ctx.beginPath();
    const act = f.agents.filter((a) => a.status === 1);
    for (let i = 0; i < act.length; i++) for (let j = i + 1; j < act.length; j++) {
      if (Math.hypot(act[i].x - act[j].x, act[i].y - act[j].y) <= state.comm_radius) {
        ctx.moveTo(...toPx(act[i].x, act[i].y)); ctx.lineTo(...toPx(act[j].x, act[j].y));
      }
    }
    ctx.stroke();
  }
  // trails, footprints, agents
  ctx.lineWidth = 1;
  trails.forEach((t, i) => {
    if (t.length < 2 || !f.agents[i] || f.agents[i].status !== 1) return;
    ctx.strokeStyle = "rgba(40,40,40,0.35)";
    ctx.beginPath();
    t.forEach((p, k) => { const [px, py] = toPx(p[0], p[1]); k ? ctx.lineTo(px, py) : ctx.moveTo(px, py); });
    ctx.stroke();
  });
  f.agents.forEach((a, i) => {
    if (a.status === 0) return;
    const [px, py] = toPx(a.x, a.y);
    const colour = a.status === 2 ? "#999" : MODE_COLOURS[a.mode] || "#000";
    const r = (f.alt ? f.alt[i].ground : state.agents.support[i] || 0) * s;
    if (a.status === 1 && r > 0) {
      ctx.strokeStyle = colour; ctx.globalAlpha = 0.35;
      ctx.beginPath(); ctx.arc(px, py, r, 0, 2 * Math.PI); ctx.stroke();
      ctx.globalAlpha = 1;
    }
    ctx.fillStyle = colour;
    ctx.beginPath(); ctx.arc(px, py, a.status === 2 ? 2.5 : 4, 0, 2 * Math.PI); ctx.fill();
    if (a.status === 1) {
      ctx.strokeStyle = colour; ctx.beginPath(); ctx.moveTo(px, py);
      ctx.lineTo(px + 8 * Math.cos(a.heading), py - 8 * Math.sin(a.heading)); ctx.stroke();
    }
    if (f.alt && a.status === 1 && Number.isFinite(f.alt[i].z)) {  // the altitude beside the agent
      ctx.save(); ctx.fillStyle = "#000"; ctx.font = "11px system-ui, sans-serif";
      ctx.textAlign = "left"; ctx.textBaseline = "bottom";
      ctx.fillText(`${i}: z ${f.alt[i].z.toFixed(2)}`, px + 6, py - 4); ctx.restore();
    }
    if (selected.has(i)) { ctx.strokeStyle = "#000"; ctx.lineWidth = 2; ctx.beginPath(); ctx.arc(px, py, 7, 0, 2 * Math.PI); ctx.stroke(); ctx.lineWidth = 1; }
  });
  f.targets.forEach((t) => {
    const [px, py] = toPx(t.x, t.y);
    ctx.strokeStyle = TASK_COLOURS[t.task % TASK_COLOURS.length]; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(px - 6, py - 6); ctx.lineTo(px + 6, py + 6);
    ctx.moveTo(px + 6, py - 6); ctx.lineTo(px - 6, py + 6); ctx.stroke(); ctx.lineWidth = 1;
  });
  ctx.restore();
  drawAxes();
  showLegend(f);
  if (drag && drag.box) {
    ctx.strokeStyle = "#000"; ctx.setLineDash([4, 3]);
    ctx.strokeRect(drag.box[0], drag.box[1], drag.box[2] - drag.box[0], drag.box[3] - drag.box[1]);
    ctx.setLineDash([]);
  }
  const act = f.agents.filter((a) => a.status === 1).length;
  $("status").textContent = `t = ${f.time.toFixed(2)} s  step ${f.step}  J = ${f.cost.toPrecision(4)}\n` +
    `${act} active of ${f.n} agents  ${f.running ? "running" : "paused"}${state.error ? "  " + state.error : ""}`;
}

// The cost chart: J (black) and each task's J_k (colours) against time, with axes; drawn from
// the first frame on (one sample is a dot), its y axis from 0 to the largest cost seen.
const CM = { left: 52, right: 12, top: 18, bottom: 30 };
function drawChart() {
  const w = chart.width, h = chart.height;
  cctx.fillStyle = "#fff"; cctx.fillRect(0, 0, w, h);
  if (!history.length) return;
  const pw = w - CM.left - CM.right, ph = h - CM.top - CM.bottom;
  const t0 = history[0][0], t1 = Math.max(history[history.length - 1][0], t0 + 1e-9);
  let top = 0;
  for (const [, c, tc] of history) top = Math.max(top, c, ...tc);
  top = top > 0 ? top * 1.05 : 1;
  const X = (t) => CM.left + ((t - t0) / (t1 - t0)) * pw;
  const Y = (v) => CM.top + ph - (v / top) * ph;
  cctx.strokeStyle = "#444"; cctx.lineWidth = 1; cctx.strokeRect(CM.left, CM.top, pw, ph);
  cctx.fillStyle = "#222"; cctx.font = "11px system-ui, sans-serif";
  cctx.textAlign = "right"; cctx.textBaseline = "middle";
  for (const v of ticks(0, top, 3)) {
    cctx.strokeStyle = "#e4e4e4"; cctx.beginPath(); cctx.moveTo(CM.left, Y(v)); cctx.lineTo(CM.left + pw, Y(v)); cctx.stroke();
    cctx.fillText(label(v), CM.left - 5, Y(v));
  }
  cctx.textAlign = "center"; cctx.textBaseline = "top";
  const span = t1 - t0 > 1e-6 ? ticks(t0, t1, 6) : [t0];
  for (const t of span) cctx.fillText(label(t), X(t), CM.top + ph + 4);
  cctx.fillText("time [s]", CM.left + pw / 2, CM.top + ph + 16);
  cctx.save(); cctx.translate(11, CM.top + ph / 2); cctx.rotate(-Math.PI / 2);
  cctx.fillText("cost J", 0, 0); cctx.restore();
  const line = (get, colour) => {
    cctx.strokeStyle = colour; cctx.fillStyle = colour; cctx.lineWidth = 1.5;
    if (history.length === 1) {  // one sample: a dot, so the chart is never blank
      cctx.beginPath(); cctx.arc(X(t0), Y(get(history[0])), 3, 0, 2 * Math.PI); cctx.fill();
      return;
    }
    cctx.beginPath();
    history.forEach((row, k) => { k ? cctx.lineTo(X(row[0]), Y(get(row))) : cctx.moveTo(X(row[0]), Y(get(row))); });
    cctx.stroke();
  };
  const tasks = history[history.length - 1][2].length;
  if (tasks > 1) for (let k = 0; k < tasks; k++) line((r) => r[2][k] || 0, TASK_COLOURS[k % TASK_COLOURS.length]);
  line((r) => r[1], "#000");
  const last = history[history.length - 1];
  cctx.fillStyle = "#000"; cctx.textAlign = "right"; cctx.textBaseline = "bottom";  // above the box
  cctx.fillText(`J = ${last[1].toPrecision(4)} at t = ${last[0].toFixed(2)} s`, CM.left + pw, CM.top - 3);
  cctx.textAlign = "start"; cctx.textBaseline = "alphabetic"; cctx.lineWidth = 1;
}

function showState() {
  $("title").textContent = `dfswarm live: ${state.name}`;
  $("save").href = `/api/save?token=${encodeURIComponent(token)}`;
  $("recording").href = `/api/recording?token=${encodeURIComponent(token)}`;
  $("radius").max = state.limits.max_brush;
  const g = state.groups[0];
  if (document.activeElement !== $("law")) $("law").value = g.law;
  if (document.activeElement !== $("speed")) {
    $("speed").value = state.speed;
    $("speed-out").textContent = state.speed;
  }
  const box = $("gains");
  const keys = Object.keys(g.gains).filter((k) => g.gains[k] !== null);
  if (box.dataset.keys !== keys.join(",") + g.law) {
    box.dataset.keys = keys.join(",") + g.law;
    box.innerHTML = "";
    for (const k of keys) {
      const label = document.createElement("label");
      const input = document.createElement("input");
      const out = document.createElement("output");
      input.type = "range"; input.min = -2; input.max = 2; input.step = 0.05; input.id = `gain-${k}`;
      input.dataset.gain = k;
      input.value = Math.log10(Math.max(g.gains[k], 1e-2));
      out.textContent = g.gains[k].toPrecision(3);
      input.oninput = () => { out.textContent = (10 ** input.value).toPrecision(3); };
      input.onchange = () => api("/api/law", { [k]: Number((10 ** input.value).toPrecision(4)) });
      label.append(`${k} `, input, " ", out);
      box.append(label);
    }
  }
  draw();
}

// ------------------------------------------------------------------ the person's tools
const tool = () => document.querySelector("input[name=tool]:checked").value;
let drag = null;
let strokeQueue = [];
let strokeTimer = null;

function canvasPoint(ev) {
  const r = field.getBoundingClientRect();
  return [(ev.clientX - r.left) * (field.width / r.width), (ev.clientY - r.top) * (field.height / r.height)];
}
function nearest(list, px, py, maxPx) {
  let best = -1, bestD = maxPx;
  list.forEach((p, i) => {
    const [qx, qy] = toPx(p.x, p.y);
    const d = Math.hypot(qx - px, qy - py);
    if (d < bestD) { best = i; bestD = d; }
  });
  return best;
}
function flushStroke() {
  strokeTimer = null;
  if (!strokeQueue.length) return;
  const op = tool() === "erase" ? "erase" : "paint";
  const pts = strokeQueue.splice(0, state.limits.max_points);
  api("/api/regions", { op, points: pts, radius: Number($("radius").value), level: Number($("level").value) });
  if (strokeQueue.length) strokeTimer = setTimeout(flushStroke, 50);
}
function brushAt(px, py) {
  const [x, y] = toWorld(px, py);
  const r = Number($("radius").value);
  const last = drag.lastBrush;
  if (last && Math.hypot(x - last[0], y - last[1]) < r / 2) return;
  drag.lastBrush = [x, y];
  strokeQueue.push([x, y]);
  if (!strokeTimer) strokeTimer = setTimeout(flushStroke, 80);
}
function targetIndex(ti) {  // the frame's target ti as (task, index within the task)
  let seen = 0;
  for (let k = 0; k < state.tasks.length; k++) {
    const n = state.tasks[k].targets.length;
    if (ti < seen + n) return [k, ti - seen];
    seen += n;
  }
  return null;
}

field.addEventListener("mousedown", (ev) => {
  if (!state || !frame) return;
  const [px, py] = canvasPoint(ev);
  const t = tool();
  drag = { start: [px, py], tool: t };
  if (t === "paint" || t === "erase") brushAt(px, py);
  else if (t === "select") {
    const ti = nearest(frame.targets, px, py, 10);
    if (ti >= 0) drag.target = targetIndex(ti);
  }
});
field.addEventListener("mousemove", (ev) => {
  if (!drag) return;
  const [px, py] = canvasPoint(ev);
  if (drag.tool === "paint" || drag.tool === "erase") brushAt(px, py);
  else if (drag.tool === "select" && !drag.target) { drag.box = [...drag.start, px, py]; draw(); }
});
window.addEventListener("mouseup", (ev) => {
  if (!drag) return;
  const d = drag;
  drag = null;
  if (!state || !frame) return;
  const [px, py] = canvasPoint(ev);
  const inside = px >= 0 && py >= 0 && px <= field.width && py <= field.height;
  if (d.tool === "add" && inside) {
    api("/api/agents", { op: "add", positions: [toWorld(px, py)] });
  } else if (d.tool === "paint" || d.tool === "erase") {
    if (strokeTimer) { clearTimeout(strokeTimer); }
    flushStroke();
  } else if (d.tool === "select" && d.target && inside && Math.hypot(px - d.start[0], py - d.start[1]) > 4) {
    api("/api/targets", { op: "move", task: d.target[0], index: d.target[1], position: toWorld(px, py) });
  } else if (d.tool === "select") {  // a click selects an agent (even one over a target)
    const moved = !d.target && Math.hypot(px - d.start[0], py - d.start[1]) > 4;
    if (!ev.shiftKey) selected.clear();
    if (moved) {
      const [ax, bx] = [Math.min(d.start[0], px), Math.max(d.start[0], px)];
      const [ay, by] = [Math.min(d.start[1], py), Math.max(d.start[1], py)];
      frame.agents.forEach((a, i) => {
        const [qx, qy] = toPx(a.x, a.y);
        if (a.status === 1 && qx >= ax && qx <= bx && qy >= ay && qy <= by) selected.add(i);
      });
    } else {
      const i = nearest(frame.agents, px, py, 8);
      if (i >= 0) selected.add(i);
    }
    draw();
  }
});

$("pause").onclick = () => api("/api/run", { action: "pause" });
$("resume").onclick = () => api("/api/run", { action: "resume" });
$("step").onclick = () => api("/api/run", { action: "step" });
$("speed").oninput = () => { $("speed-out").textContent = $("speed").value; };
$("speed").onchange = () => api("/api/run", { action: "speed", speed: Number($("speed").value) });
$("radius").oninput = () => { $("radius-out").textContent = $("radius").value; };
$("level").oninput = () => { $("level-out").textContent = $("level").value; };
$("law").onchange = () => api("/api/law", { law: $("law").value });
$("undo").onclick = () => api("/api/undo", {});
$("lose").onclick = () => {
  if (!selected.size) { $("message").textContent = "select agents first (click or drag a box)"; return; }
  api("/api/agents", { op: "lose", agents: [...selected] }).then(() => selected.clear());
};

refreshState().then(connect);

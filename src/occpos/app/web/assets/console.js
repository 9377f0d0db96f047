// occpos live console: floor map (canvas, metres), zones, health, events, camera images. No framework, no CDN.
// Test hook: window.occpos.toPage(x, y) -> [left, top] CSS px of a floor point (m) on the page;
// occpos.colour(id); occpos.updates (states received); occpos.hold = true freezes the drawing;
// occpos.drawn (the state last drawn).
"use strict";

const CHI2_95 = 5.991;            // chi-square, 2 degrees of freedom, 95 %: the ellipse holds the person w.p. 0.95
const MARGIN = { l: 56, r: 14, t: 14, b: 44 };   // px around the plot for ticks and axis titles
const STATE_RGB = { clear: [46, 125, 50], warning: [239, 108, 0], protective: [198, 40, 40],
                    fault: [106, 27, 154], inactive: [150, 150, 150] };

const occpos = { updates: 0, hold: false, drawn: null, scene: null, state: null, view: null, trails: new Map() };
window.occpos = occpos;

function $(id) { return document.getElementById(id); }
function rgba(c, a) { return `rgba(${c[0]},${c[1]},${c[2]},${a})`; }
function stateRgb(s) { return STATE_RGB[s] || STATE_RGB.fault; }

occpos.colour = function (id) {
  const pal = (occpos.scene && occpos.scene.palette) || ["#1f77b4"];
  return id > 0 ? pal[(id - 1) % pal.length] : "#a0a0a0";
};

// ------------------------------------------------------------------ the map transform (metres <-> canvas px)
function makeView(canvas, extent) {
  const [x0, y0, x1, y1] = extent;
  // the canvas' height follows the extent's aspect (metres are square on screen), within 300 px and the window
  const w = canvas.clientWidth, sw = (w - MARGIN.l - MARGIN.r) / (x1 - x0);
  const h = Math.round(Math.min(Math.max(sw * (y1 - y0) + MARGIN.t + MARGIN.b, 300), 0.85 * window.innerHeight));
  const s = Math.min(sw, (h - MARGIN.t - MARGIN.b) / (y1 - y0));
  return { x0, y0, x1, y1, s, w, h,
           px: (x) => MARGIN.l + (x - x0) * s,
           py: (y) => MARGIN.t + (y1 - y) * s };
}

occpos.toPage = function (x, y) {
  const v = occpos.view, r = $("map").getBoundingClientRect();
  return [r.left + window.scrollX + v.px(x), r.top + window.scrollY + v.py(y)];
};

function niceStep(span) {
  for (const st of [0.5, 1, 2, 5, 10, 20, 50, 100]) { if (span / st <= 20) return st; }
  return 200;
}

function drawGrid(ctx, v) {
  const step = niceStep(Math.max(v.x1 - v.x0, v.y1 - v.y0));
  ctx.strokeStyle = "#e3e3e3"; ctx.fillStyle = "#333"; ctx.lineWidth = 1; ctx.font = "12px sans-serif";
  const bottom = v.py(v.y0), right = v.px(v.x1);
  ctx.textAlign = "center"; ctx.textBaseline = "top";
  for (let x = Math.ceil(v.x0 / step) * step; x <= v.x1 + 1e-9; x += step) {
    ctx.beginPath(); ctx.moveTo(v.px(x), MARGIN.t); ctx.lineTo(v.px(x), bottom); ctx.stroke();
    ctx.fillText(String(+x.toFixed(2)), v.px(x), bottom + 4);
  }
  ctx.textAlign = "right"; ctx.textBaseline = "middle";
  for (let y = Math.ceil(v.y0 / step) * step; y <= v.y1 + 1e-9; y += step) {
    ctx.beginPath(); ctx.moveTo(MARGIN.l, v.py(y)); ctx.lineTo(right, v.py(y)); ctx.stroke();
    ctx.fillText(String(+y.toFixed(2)), MARGIN.l - 5, v.py(y));
  }
  ctx.strokeStyle = "#888"; ctx.strokeRect(MARGIN.l, MARGIN.t, right - MARGIN.l, bottom - MARGIN.t);
  ctx.font = "13px sans-serif"; ctx.textAlign = "center"; ctx.textBaseline = "bottom";
  ctx.fillText("x (m)", (MARGIN.l + right) / 2, v.h - 2);
  ctx.save(); ctx.translate(14, (MARGIN.t + bottom) / 2); ctx.rotate(-Math.PI / 2);
  ctx.textBaseline = "middle"; ctx.fillText("y (m)", 0, 0); ctx.restore();
}

function pathOf(ctx, v, pts, close) {
  ctx.beginPath();
  pts.forEach((p, i) => (i ? ctx.lineTo(v.px(p[0]), v.py(p[1])) : ctx.moveTo(v.px(p[0]), v.py(p[1]))));
  if (close) ctx.closePath();
}

function drawCameras(ctx, v, cams) {
  for (const c of cams) {
    pathOf(ctx, v, c.coverage, true);
    ctx.fillStyle = "rgba(33,150,243,0.10)"; ctx.fill();
    ctx.strokeStyle = "rgba(33,150,243,0.6)"; ctx.lineWidth = 1; ctx.stroke();
    const [cx, cy] = c.position, yaw = c.yaw_deg * Math.PI / 180, half = c.hfov_deg * Math.PI / 360;
    const len = 1.5;  // m: length of the field-of-view wedge's sides
    ctx.beginPath(); ctx.moveTo(v.px(cx + len * Math.cos(yaw - half)), v.py(cy + len * Math.sin(yaw - half)));
    ctx.lineTo(v.px(cx), v.py(cy));
    ctx.lineTo(v.px(cx + len * Math.cos(yaw + half)), v.py(cy + len * Math.sin(yaw + half)));
    ctx.strokeStyle = "#1565c0"; ctx.lineWidth = 2; ctx.stroke();
    ctx.fillStyle = "#1565c0"; ctx.fillRect(v.px(cx) - 4, v.py(cy) - 4, 8, 8);
    ctx.font = "12px sans-serif"; ctx.textAlign = "left"; ctx.textBaseline = "bottom";
    ctx.fillText(c.name, v.px(cx) + 6, v.py(cy) - 4);
  }
}

function drawZones(ctx, v, zones, states, S0, perZone) {
  const byName = new Map((states || []).map((z) => [z.name, z]));
  ctx.lineJoin = "round";
  zones.forEach((z, i) => {
    const S = perZone && perZone[i] != null ? perZone[i] : S0;  // S per zone where the scene gives it
    const st = byName.get(z.name), c = stateRgb(st ? st.state : "fault");
    // the outer edge of a stroke of width 2 d (round joins) is the polygon grown by d: the bands S + margin, S
    pathOf(ctx, v, z.polygon, true);
    ctx.strokeStyle = rgba(c, 0.12); ctx.lineWidth = Math.max(1, 2 * (S + z.warning_margin) * v.s); ctx.stroke();
    ctx.strokeStyle = rgba(c, 0.22); ctx.lineWidth = Math.max(1, 2 * S * v.s); ctx.stroke();
    ctx.fillStyle = rgba(c, 0.55); ctx.fill();
    ctx.strokeStyle = rgba(c, 1); ctx.lineWidth = 2; ctx.stroke();
    const cx = z.polygon.reduce((a, p) => a + p[0], 0) / z.polygon.length;
    const cy = z.polygon.reduce((a, p) => a + p[1], 0) / z.polygon.length;
    ctx.fillStyle = "#000"; ctx.font = "bold 12px sans-serif"; ctx.textAlign = "center";
    ctx.textBaseline = "middle"; ctx.fillText(z.name, v.px(cx), v.py(cy));
  });
}

function ellipse(cov) {
  // [xx, xy, yy] m^2 -> semi-axes (m) of the 95 % ellipse and the major axis' angle (rad, world)
  const [a, b, c] = cov, m = (a + c) / 2, d = Math.sqrt(((a - c) / 2) ** 2 + b * b);
  return [Math.sqrt(CHI2_95 * Math.max(m + d, 0)), Math.sqrt(CHI2_95 * Math.max(m - d, 0)),
          0.5 * Math.atan2(2 * b, a - c)];
}

function drawPeople(ctx, v, people) {
  for (const p of people) {   // trails first, under everything
    const tr = occpos.trails.get(p.track_id);
    if (tr && tr.length > 1) {
      pathOf(ctx, v, tr.map((q) => [q[1], q[2]]), false);
      ctx.strokeStyle = occpos.colour(p.track_id); ctx.globalAlpha = 0.5; ctx.lineWidth = 2; ctx.stroke();
      ctx.globalAlpha = 1;
    }
  }
  for (const p of people) {
    if (p.x === null || p.y === null) continue;
    const col = occpos.colour(p.track_id), X = v.px(p.x), Y = v.py(p.y);
    if (p.cov.every((q) => q !== null)) {
      const [r1, r2, ang] = ellipse(p.cov);
      ctx.beginPath(); ctx.ellipse(X, Y, Math.max(r1 * v.s, 1), Math.max(r2 * v.s, 1), -ang, 0, 2 * Math.PI);
      ctx.strokeStyle = col; ctx.lineWidth = 1.5; ctx.setLineDash(p.predicted ? [4, 3] : []); ctx.stroke();
      ctx.setLineDash([]);
    }
    if (p.vx !== null && p.vy !== null && Math.hypot(p.vx, p.vy) > 0.05) {
      const ex = v.px(p.x + p.vx), ey = v.py(p.y + p.vy), ang = Math.atan2(ey - Y, ex - X);
      ctx.beginPath(); ctx.moveTo(X, Y); ctx.lineTo(ex, ey);
      ctx.lineTo(ex - 8 * Math.cos(ang - 0.4), ey - 8 * Math.sin(ang - 0.4)); ctx.moveTo(ex, ey);
      ctx.lineTo(ex - 8 * Math.cos(ang + 0.4), ey - 8 * Math.sin(ang + 0.4));
      ctx.strokeStyle = col; ctx.lineWidth = 2; ctx.stroke();
    }
  }
  for (const p of people) {   // dots and ids last, on top
    if (p.x === null || p.y === null) continue;
    const col = occpos.colour(p.track_id), X = v.px(p.x), Y = v.py(p.y);
    ctx.beginPath(); ctx.arc(X, Y, 6, 0, 2 * Math.PI);
    ctx.fillStyle = p.predicted ? "#fff" : col; ctx.fill();
    ctx.strokeStyle = p.predicted ? col : "#000"; ctx.lineWidth = p.predicted ? 2 : 1; ctx.stroke();
    ctx.font = "bold 13px sans-serif"; ctx.textAlign = "left"; ctx.textBaseline = "bottom";
    ctx.fillStyle = "#000"; ctx.fillText(String(p.track_id) + (p.predicted ? "?" : ""), X + 9, Y - 7);
  }
}

// the map's extent: the scene's, grown (never shrunk) to hold every person seen, 1 m around them
function grownExtent(ext, people) {
  for (const p of people) {
    if (p.x === null || p.y === null) continue;
    ext = [Math.min(ext[0], p.x - 1), Math.min(ext[1], p.y - 1), Math.max(ext[2], p.x + 1), Math.max(ext[3], p.y + 1)];
  }
  return ext;
}

function draw() {
  const sc = occpos.scene, canvas = $("map");
  if (!sc) return;
  if (occpos.state) occpos.extent = grownExtent(occpos.extent || sc.extent, occpos.state.people);
  const v = makeView(canvas, occpos.extent || sc.extent), dpr = window.devicePixelRatio || 1;
  canvas.width = Math.round(v.w * dpr); canvas.height = Math.round(v.h * dpr); canvas.style.height = v.h + "px";
  occpos.view = v;
  const ctx = canvas.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, v.w, v.h);
  drawGrid(ctx, v);
  ctx.save(); ctx.beginPath(); ctx.rect(MARGIN.l, MARGIN.t, v.w - MARGIN.l - MARGIN.r, v.h - MARGIN.t - MARGIN.b);
  ctx.clip();
  drawCameras(ctx, v, sc.cameras);
  const st = occpos.state;
  drawZones(ctx, v, sc.zones, st && st.zones, sc.separation, sc.separations);
  if (st) drawPeople(ctx, v, st.people);
  ctx.restore();
  occpos.drawn = st;
}

// ------------------------------------------------------------------ panels
function cell(tr, text, cls) {
  const td = document.createElement("td");
  td.textContent = text;
  if (cls) td.className = cls;
  tr.appendChild(td);
  return td;
}

function fmt(v, k) { return v === null || v === undefined ? "-" : (k === undefined ? String(v) : v.toFixed(k)); }

function showHealth(st) {
  const body = $("health").tBodies[0];
  body.replaceChildren();
  for (const c of st.health.cameras) {
    const tr = document.createElement("tr");
    cell(tr, c.name); cell(tr, fmt(c.fps, 1));
    cell(tr, `${c.latency_p50 === null ? "-" : (1e3 * c.latency_p50).toFixed(0)} / ` +
             `${c.latency_p99 === null ? "-" : (1e3 * c.latency_p99).toFixed(0)}`);
    cell(tr, fmt(c.last_frame_age, 1)); cell(tr, fmt(c.dropped)); cell(tr, fmt(c.reconnects));
    cell(tr, c.state, c.state);
    body.appendChild(tr);
  }
  $("broker").textContent = st.health.broker;
  $("npeople").textContent = String(st.people.length);
  $("frame").textContent = String(st.frame);
  $("ftime").textContent = fmt(st.time, 2);
}

const activeBoxes = new Map();

function showZones(st) {
  const body = $("zones").tBodies[0];
  const known = new Map(st.zones.map((z) => [z.name, z]));
  for (const z of occpos.scene.zones) {
    let tr = body.querySelector(`tr[data-zone="${CSS.escape(z.name)}"]`);
    if (!tr) {
      tr = document.createElement("tr"); tr.dataset.zone = z.name;
      cell(tr, z.name);
      const box = document.createElement("input"); box.type = "checkbox"; box.checked = true;
      activeBoxes.set(z.name, box); cell(tr, "").appendChild(box);
      cell(tr, "-", "state"); cell(tr, "-");
      const btn = document.createElement("button"); btn.type = "button"; btn.textContent = "reset interlock";
      btn.addEventListener("click", () => write(`/api/zones/${encodeURIComponent(z.name)}/reset`, {}));
      cell(tr, "").appendChild(btn);
      body.appendChild(tr);
    }
    const d = known.get(z.name), tds = tr.children;
    tds[2].textContent = d ? d.state : "-"; tds[2].className = "state " + (d ? d.state : "");
    tds[3].textContent = d ? fmt(d.min_margin, 2) : "-";
  }
}

function write(url, body) {
  fetch(url, { method: "POST", headers: { "Content-Type": "application/json",
                                         Authorization: "Bearer " + $("token").value },
               body: JSON.stringify(body) })
    .then((r) => r.json().then((j) => { $("write-result").textContent = r.ok ? "done" : j.error; }))
    .catch((e) => { $("write-result").textContent = String(e); });
}

$("apply-active").addEventListener("click", () => {
  write("/api/zones/active", { zones: [...activeBoxes].filter(([, b]) => b.checked).map(([n]) => n) });
});

function showVideos(names) {
  const box = $("videos");
  for (const n of names) {
    if (box.querySelector(`img[data-camera="${CSS.escape(n)}"]`)) continue;
    const img = document.createElement("img");
    img.dataset.camera = n; img.alt = "camera " + n; img.src = "/video/" + encodeURIComponent(n);
    box.appendChild(img);
    $("novideo").hidden = true;
  }
}

function pollEvents() {
  fetch("/api/events").then((r) => r.json()).then((j) => {
    const ol = $("events");
    ol.replaceChildren();
    for (const e of j.events.slice(-20).reverse()) {
      const li = document.createElement("li");
      li.textContent = `${e.zone}: ${e.previous || "-"} -> ${e.state} (frame ${fmt(e.frame)}) ${e.reason}`;
      li.className = e.state;
      ol.appendChild(li);
    }
  }).catch(() => {});
}

function loadScene() {
  return fetch("/api/scene").then((r) => r.json()).then((sc) => {
    occpos.scene = sc;
    showVideos(sc.video || []);
    draw();
  }).catch(() => {});
}

// ------------------------------------------------------------------ live state
function addTrails(st) {
  const keep = occpos.scene ? occpos.scene.trail_s : 5;
  for (const p of st.people) {
    if (p.x === null || p.y === null) continue;
    if (!occpos.trails.has(p.track_id)) occpos.trails.set(p.track_id, []);
    occpos.trails.get(p.track_id).push([st.time, p.x, p.y]);
  }
  for (const [id, tr] of occpos.trails) {
    while (tr.length && tr[0][0] < st.time - keep) tr.shift();
    if (!tr.length) occpos.trails.delete(id);
  }
}

function onState(st) {
  occpos.updates += 1;
  if (occpos.hold) return;
  occpos.state = st;
  addTrails(st);
  draw();
  showHealth(st);
  if (occpos.scene) showZones(st);
}

function connect() {
  const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
  ws.onopen = () => { $("status").textContent = "live"; $("status").className = "status ok"; };
  ws.onmessage = (m) => onState(JSON.parse(m.data));
  ws.onclose = (e) => {
    $("status").className = "status bad";
    $("status").textContent = e.code === 1001 ? "the job ended" : "disconnected, retrying";
    if (e.code !== 1001) setTimeout(connect, 1000);
  };
}

window.addEventListener("resize", draw);
setInterval(() => { $("clock").textContent = new Date().toLocaleTimeString(); }, 1000);
setInterval(pollEvents, 2000);
setInterval(loadScene, 5000);  // the separation S follows the live response time; video feeds appear
loadScene().then(connect);

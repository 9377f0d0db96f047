"""``occpos calibrate pick``: click landmark pixels on a frame in a local web page, write ``POINTS.csv``.

A standard-library HTTP server on 127.0.0.1 serves one plain HTML/JS page, the image and the landmark list.
The user clicks each landmark in turn (zoom buttons / keys, undo, skip; a small floor map in the corner, SVG drawn
from the landmark list, shows where on the floor the landmark to click is: x right, y up, one scale, a scale
bar); the page POSTs the clicks as JSON and the server writes ``id,u,v`` (pixels of the ORIGINAL image,
OpenCV convention: pixel centres at integers, so the page maps a click at CSS offset ``o`` on an image
displayed with scale ``s`` to ``o / s - 0.5``) and stops.

Test hook: ``?auto=u1,v1;u2,v2;skip;...`` replays clicks (original pixels) through the same click handler,
converting them to screen coordinates with the page's current display scale, then saves.
"""

from __future__ import annotations

import json
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np

from occpos.camera.landmarks import read_landmarks, write_points
from occpos.errors import InputError
from occpos.jsonio import to_json

_MAX_POST = 1 << 20  # bytes: a few hundred clicks are < 20 kB
_BROWSER_TYPES = {".jpg": "image/jpeg", ".jpeg": "image/jpeg", ".png": "image/png", ".bmp": "image/bmp",
                  ".webp": "image/webp", ".gif": "image/gif"}

PAGE = r"""<!doctype html>
<html><head><meta charset="utf-8"><title>occpos: pick landmarks</title>
<style>
 body { margin: 0; font: 14px sans-serif; background: #222; color: #eee; }
 #bar { position: sticky; top: 0; z-index: 2; background: #333; padding: 6px 8px; display: flex; gap: 8px;
        align-items: center; flex-wrap: wrap; }
 #prompt { font-weight: bold; color: #ffd54f; min-width: 22em; }
 button { font: inherit; }
 #wrap { position: relative; display: inline-block; cursor: crosshair; }
 #img { display: block; user-select: none; -webkit-user-drag: none; }
 .mk { position: absolute; width: 14px; height: 14px; margin: -8px 0 0 -8px; border: 2px solid #0f0;
       border-radius: 50%; pointer-events: none; }
 .lb { position: absolute; color: #0f0; font-weight: bold; text-shadow: 0 0 3px #000; pointer-events: none;
       transform: translate(9px, -20px); }
 #msg { color: #8f8; } #err { color: #f88; }
 #mapbox { position: fixed; right: 8px; bottom: 8px; z-index: 3; background: rgba(255,255,255,0.92);
           border: 1px solid #888; pointer-events: none; color: #000; font: 11px sans-serif; }
 #mapbox.hidden { display: none; }
 #map text { font: 11px sans-serif; }
 #map .todo { fill: #fff; stroke: #333; } #map .done { fill: #2a2; stroke: #060; }
 #map .skipped { fill: #bbb; stroke: #777; } #map .cur { fill: #ffd54f; stroke: #c00; stroke-width: 3; }
</style></head><body>
<div id="bar">
 <span id="prompt">loading...</span>
 <button id="undo" title="u / Backspace">Undo</button>
 <button id="skip" title="s: landmark not visible">Skip</button>
 <button id="zout" title="-">Zoom -</button><button id="zin" title="+">Zoom +</button>
 <button id="fit" title="0">Fit</button>
 <button id="save" title="Enter">Save</button>
 <button id="maptoggle" title="m: the floor map of the landmarks">Map</button>
 <span id="zoom"></span> <span id="pos"></span> <span id="msg"></span> <span id="err"></span>
</div>
<div id="wrap"><img id="img" src="image" alt="frame"></div>
<div id="mapbox"><svg id="map" width="220" height="220" xmlns="http://www.w3.org/2000/svg"></svg></div>
<script>
"use strict";
let meta = null, points = [], order = 0, zoom = 1;
const img = document.getElementById("img"), wrap = document.getElementById("wrap");
const $ = (id) => document.getElementById(id);

function scale() {                     // displayed CSS px per original image pixel
  const r = img.getBoundingClientRect();
  return [r.width / img.naturalWidth, r.height / img.naturalHeight, r];
}
function setZoom(z) {
  zoom = Math.max(0.05, Math.min(16, z));
  img.style.width = (img.naturalWidth * zoom) + "px";
  img.style.height = (img.naturalHeight * zoom) + "px";
  $("zoom").textContent = "zoom " + zoom.toFixed(2);
  redraw();
}
function fit() { setZoom(Math.min(1, (window.innerWidth - 4) / img.naturalWidth)); }
function current() { return order < meta.landmarks.length ? meta.landmarks[order] : null; }
function prompt() {
  const lm = current();
  $("prompt").textContent = lm ? `Click landmark ${lm.id} (x=${lm.x} m, y=${lm.y} m, z=${lm.z} m)  ` +
      `[${order + 1}/${meta.landmarks.length}]` : `All landmarks done (${points.length} clicked): Save`;
}
const MAP = 220, PAD = 26;              // floor map: px size, px margin
function mapScale() {                  // metres -> map px: one scale on both axes, x right, y up
  const xs = meta.landmarks.map((l) => l.x), ys = meta.landmarks.map((l) => l.y);
  const x0 = Math.min(...xs), y0 = Math.min(...ys);
  const span = Math.max(Math.max(...xs) - x0, Math.max(...ys) - y0, 1);
  const k = (MAP - 2 * PAD) / span;
  return [(x) => PAD + (x - x0) * k, (y) => MAP - PAD - (y - y0) * k, k];
}
function svgEl(tag, attrs, text) {
  const e = document.createElementNS("http://www.w3.org/2000/svg", tag);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
}
function drawMap() {                   // where the landmark to click is on the floor
  const svg = $("map"); svg.replaceChildren();
  if (!meta || !meta.landmarks.length) return;
  const [mx, my, k] = mapScale(), cur = current();
  const state = new Map(points.map((p) => [p.id, p.skipped ? "skipped" : "done"]));
  svg.appendChild(svgEl("text", { x: 4, y: 12 }, "floor (m): x right, y up"));
  const bar = Math.pow(10, Math.floor(Math.log10((MAP - 2 * PAD) / k / 2)));   // scale bar: 1, 10, 0.1 m ...
  svg.appendChild(svgEl("line", { x1: 6, y1: MAP - 8, x2: 6 + bar * k, y2: MAP - 8, stroke: "#000" }));
  svg.appendChild(svgEl("text", { x: 10 + bar * k, y: MAP - 4 }, `${bar} m`));
  for (const lm of meta.landmarks) {
    const cls = cur && lm.id === cur.id ? "cur" : (state.get(lm.id) || "todo");
    svg.appendChild(svgEl("circle", { cx: mx(lm.x), cy: my(lm.y), r: cls === "cur" ? 7 : 4, class: cls,
                                      "data-id": lm.id }));
    svg.appendChild(svgEl("text", { x: mx(lm.x) + 6, y: my(lm.y) - 6 }, lm.id));
  }
}
function redraw() {
  wrap.querySelectorAll(".mk,.lb").forEach((e) => e.remove());
  const [sx, sy] = scale();
  for (const p of points) {
    const x = (p.u + 0.5) * sx, y = (p.v + 0.5) * sy;
    const m = document.createElement("div"); m.className = "mk"; m.style.left = x + "px"; m.style.top = y + "px";
    const l = document.createElement("div"); l.className = "lb"; l.style.left = x + "px"; l.style.top = y + "px";
    l.textContent = p.id; wrap.appendChild(m); wrap.appendChild(l);
  }
  prompt();
  drawMap();
}
function handleClick(ev) {             // the one click path: real mouse events and the ?auto= replay
  const lm = current(); if (!lm) return;
  const [sx, sy, r] = scale();
  const u = (ev.clientX - r.left) / sx - 0.5, v = (ev.clientY - r.top) / sy - 0.5;
  points.push({ id: lm.id, u: u, v: v, skipped: false });
  order += 1; redraw();
}
function skip() { const lm = current(); if (!lm) return; points.push({ id: lm.id, skipped: true }); order += 1;
                  redraw(); }
function undo() { if (!points.length) return; points.pop(); order -= 1; redraw(); }
async function save() {
  const clicked = points.filter((p) => !p.skipped).map((p) => ({ id: p.id, u: p.u, v: p.v }));
  const r = await fetch("points", { method: "POST", headers: { "Content-Type": "application/json" },
                                    body: JSON.stringify({ points: clicked }) });
  const body = await r.json();
  if (r.ok) { $("msg").textContent = `saved ${body.n} points to ${body.path}; you can close this page`;
              $("err").textContent = ""; } else { $("err").textContent = body.error; }
}
img.addEventListener("click", handleClick);
img.addEventListener("mousemove", (ev) => {
  const [sx, sy, r] = scale();
  $("pos").textContent = `u=${((ev.clientX - r.left) / sx - 0.5).toFixed(1)} ` +
                         `v=${((ev.clientY - r.top) / sy - 0.5).toFixed(1)} px`;
});
$("undo").onclick = undo; $("skip").onclick = skip; $("save").onclick = save; $("fit").onclick = fit;
$("zin").onclick = () => setZoom(zoom * 1.5); $("zout").onclick = () => setZoom(zoom / 1.5);
$("maptoggle").onclick = () => $("mapbox").classList.toggle("hidden");
document.addEventListener("keydown", (ev) => {
  if (ev.key === "u" || ev.key === "Backspace") undo();
  else if (ev.key === "s") skip();
  else if (ev.key === "+" || ev.key === "=") setZoom(zoom * 1.5);
  else if (ev.key === "-") setZoom(zoom / 1.5);
  else if (ev.key === "0") fit();
  else if (ev.key === "Enter") save();
  else if (ev.key === "m") $("mapbox").classList.toggle("hidden");
});
function replay(spec) {                // test hook: original pixels -> screen coords -> handleClick
  for (const item of spec.split(";")) {
    if (item === "skip") { skip(); continue; }
    const [u, v] = item.split(",").map(Number);
    const [sx, sy, r] = scale();
    handleClick({ clientX: r.left + (u + 0.5) * sx, clientY: r.top + (v + 0.5) * sy });
  }
  return save();
}
async function start() {
  meta = await (await fetch("meta")).json();
  document.title = `occpos: pick ${meta.landmarks.length} landmarks on ${meta.image}`;
  const q = new URLSearchParams(location.search);
  if (q.get("zoom")) setZoom(Number(q.get("zoom"))); else fit();
  if (q.get("auto")) await replay(q.get("auto"));
}
if (img.complete && img.naturalWidth) start(); else img.addEventListener("load", start);
</script></body></html>
"""


class PickServer:
    """Serve the picking page for ``image`` and ``landmarks``; :meth:`wait` returns once POINTS.csv is written.

    ``port=0`` picks a free port; :attr:`url` is the page address (always 127.0.0.1).
    """

    def __init__(self, image: str | Path, landmarks: str | Path, out: str | Path, port: int = 0) -> None:
        import cv2

        self.image_path, self.out = Path(image), Path(out)
        if not self.image_path.is_file():
            raise InputError(f"{self.image_path}: image not found")
        frame = cv2.imread(str(self.image_path), cv2.IMREAD_COLOR)
        if frame is None:
            raise InputError(f"{self.image_path}: cannot read as an image")
        self.size = (int(frame.shape[1]), int(frame.shape[0]))
        ctype = _BROWSER_TYPES.get(self.image_path.suffix.lower())
        if ctype is None:  # e.g. TIFF/PGM: browsers cannot show them; serve a lossless PNG of the same pixels
            self.image_bytes, self.image_type = cv2.imencode(".png", frame)[1].tobytes(), "image/png"
        else:
            self.image_bytes, self.image_type = self.image_path.read_bytes(), ctype
        self.landmarks = read_landmarks(landmarks)
        self.done = threading.Event()
        self.written: Path | None = None
        self.error: str | None = None
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, fmt: str, *args: object) -> None:  # quiet: the CLI prints what matters
                return

            def _send(self, code: int, body: bytes, ctype: str) -> None:
                self.send_response(code)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(body)

            def _json(self, code: int, obj: dict) -> None:
                self._send(code, to_json(obj).encode(), "application/json")

            def do_GET(self) -> None:  # noqa: N802 (http.server API)
                path = self.path.split("?", 1)[0]
                if path in ("/", "/index.html"):
                    self._send(200, PAGE.encode(), "text/html; charset=utf-8")
                elif path == "/image":
                    self._send(200, server.image_bytes, server.image_type)
                elif path == "/meta":
                    self._json(200, server.meta())
                else:
                    self._json(404, {"error": f"no such page {path}"})

            def do_POST(self) -> None:  # noqa: N802
                if self.path.split("?", 1)[0] != "/points":
                    self._json(404, {"error": "POST to /points"})
                    return
                n = int(self.headers.get("Content-Length") or 0)
                if n <= 0 or n > _MAX_POST:
                    self._json(HTTPStatus.REQUEST_ENTITY_TOO_LARGE if n > 0 else 400, {"error": "bad body size"})
                    return
                try:
                    data = json.loads(self.rfile.read(n))
                    path = server.accept(data)
                except (ValueError, InputError) as exc:
                    self._json(400, {"error": str(exc)})
                    return
                self._json(200, {"path": str(path), "n": len(data["points"])})
                server.done.set()

        self.httpd = ThreadingHTTPServer(("127.0.0.1", int(port)), Handler)
        self.httpd.daemon_threads = True
        self.port = int(self.httpd.server_address[1])
        self.url = f"http://127.0.0.1:{self.port}/"
        self._thread: threading.Thread | None = None

    def meta(self) -> dict:
        lm = self.landmarks
        return {"image": self.image_path.name, "image_size": list(self.size),
                "landmarks": [{"id": i, "x": float(x), "y": float(y), "z": float(z)}
                              for i, (x, y, z) in zip(lm.ids, lm.values, strict=True)]}

    def accept(self, data: object) -> Path:
        """Validate the posted clicks and write POINTS.csv atomically; returns its path."""
        if not isinstance(data, dict) or not isinstance(data.get("points"), list):
            raise ValueError("expected JSON {\"points\": [{\"id\", \"u\", \"v\"}, ...]}")
        known = set(self.landmarks.ids)
        ids, uv = [], []
        w, h = self.size
        for p in data["points"]:
            pid, u, v = str(p.get("id")), p.get("u"), p.get("v")
            if pid not in known:
                raise ValueError(f"unknown landmark id {pid!r}")
            if pid in ids:
                raise ValueError(f"landmark {pid} clicked twice")
            if not all(isinstance(c, (int, float)) and np.isfinite(c) for c in (u, v)):
                raise ValueError(f"landmark {pid}: pixel is not a finite number")
            if not (-0.5 <= u <= w - 0.5 and -0.5 <= v <= h - 0.5):
                raise ValueError(f"landmark {pid}: pixel ({u:.1f}, {v:.1f}) outside the {w}x{h} image")
            ids.append(pid)
            uv.append((float(u), float(v)))
        if not ids:
            raise ValueError("no landmarks clicked")
        write_points(self.out, ids, np.array(uv))
        self.written = self.out
        return self.out

    def start(self) -> None:
        self._thread = threading.Thread(target=self.httpd.serve_forever, kwargs={"poll_interval": 0.1},
                                        daemon=True)
        self._thread.start()

    def wait(self, timeout: float | None = None) -> Path | None:
        """Block until the points are saved (or ``timeout`` s); then stop the server. Returns the CSV path."""
        try:
            self.done.wait(timeout)
        finally:
            self.close()
        return self.written

    def close(self) -> None:
        if self._thread is not None:
            self.httpd.shutdown()
            self._thread.join(timeout=5)
            self._thread = None
        self.httpd.server_close()

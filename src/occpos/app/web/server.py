"""The console's HTTP / WebSocket server: a starlette app run by uvicorn in its own thread and event loop.

Read-only endpoints are open; the writes (``POST /api/zones/active``, ``POST /api/zones/NAME/reset``) need
``Authorization: Bearer TOKEN`` with the token of ``web.token_file`` (compared in constant time): no token
configured -> 403, a missing or wrong one -> 401. Only the packaged assets are served, looked up by exact name
(no file-system path is ever built from a request).
"""

from __future__ import annotations

import asyncio
import contextlib
import hmac
import json
import threading
from collections.abc import AsyncIterator
from importlib import resources
from typing import Any

import uvicorn
from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.requests import Request
from starlette.responses import JSONResponse, Response, StreamingResponse
from starlette.routing import Route, WebSocketRoute
from starlette.websockets import WebSocket, WebSocketDisconnect

from occpos.app.web.address import Address, listen
from occpos.app.web.consumer import WebConsumer
from occpos.app.web.metrics import CONTENT_TYPE
from occpos.app.web.video import BOUNDARY, FIRST_BOUNDARY, mjpeg_part
from occpos.errors import InputError, SourceError

ASSETS = {"index.html": "text/html; charset=utf-8", "console.js": "text/javascript; charset=utf-8",
          "console.css": "text/css; charset=utf-8"}
# without frames (a stalled source) the WebSocket still sends the state every second: the health's ages grow and
# the zone consumer's watchdog faults show
HEARTBEAT_S = 1.0
MAX_BODY = 16_384  # bytes of a write request's JSON body (a list of zone names)
START_TIMEOUT_S = 10.0
# uvicorn's WebSocket protocol on the websockets package: the sans-I/O one where this uvicorn has it (>= 0.35;
# its older 'websockets' implementation is deprecated there)
_WS = "websockets-sansio" if "websockets-sansio" in uvicorn.config.WS_PROTOCOLS else "websockets"
HEADERS = {"Cache-Control": "no-store", "X-Content-Type-Options": "nosniff",
           "Content-Security-Policy": "default-src 'self'; img-src 'self' data:; connect-src 'self'"}


def _dumps(obj: Any) -> str:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False)


def load_assets() -> dict[str, bytes]:
    """The packaged page files (occpos/app/web/assets), read once."""
    root = resources.files("occpos.app.web") / "assets"
    return {name: (root / name).read_bytes() for name in ASSETS}


class _Handlers:
    """The endpoints over one :class:`WebConsumer`."""

    def __init__(self, console: WebConsumer) -> None:
        self.c = console
        self.assets = load_assets()

    async def page(self, request: Request) -> Response:
        return Response(self.assets["index.html"], media_type=ASSETS["index.html"], headers=HEADERS)

    async def static(self, request: Request) -> Response:
        name = request.path_params["name"]
        if name not in self.assets:
            return JSONResponse({"error": "not found"}, 404, headers=HEADERS)
        return Response(self.assets[name], media_type=ASSETS[name], headers=HEADERS)

    async def state(self, request: Request) -> Response:
        _, st = self.c.state()
        if st is None:
            return JSONResponse({"error": "no frame yet"}, 503, headers=HEADERS)
        return Response(_dumps(st), media_type="application/json", headers=HEADERS)

    async def scene(self, request: Request) -> Response:
        return Response(_dumps(self.c.scene()), media_type="application/json", headers=HEADERS)

    async def events(self, request: Request) -> Response:
        return Response(_dumps({"events": self.c.events()}), media_type="application/json", headers=HEADERS)

    async def metrics(self, request: Request) -> Response:
        return Response(self.c.metrics_text(), headers={**HEADERS, "Content-Type": CONTENT_TYPE})

    async def ws(self, websocket: WebSocket) -> None:
        hub = self.c.hub
        if not hub.admit():
            await websocket.accept()
            await websocket.close(code=1013)  # try again later: web.max_clients are connected
            return
        try:
            await websocket.accept()
            await _push_states(websocket, self.c)
        except (WebSocketDisconnect, RuntimeError, OSError):
            pass  # the client went away
        finally:
            hub.leave()

    async def video(self, request: Request) -> Response:
        feed = self.c.feeds.get(request.path_params["camera"])
        if feed is None:
            return JSONResponse({"error": "no frames of this camera in this job"}, 404, headers=HEADERS)
        if not self.c.hub.admit():
            return JSONResponse({"error": "too many clients"}, 503, headers=HEADERS)
        return _ClientStream(self.c.hub, _mjpeg(self.c, feed), headers=HEADERS,
                             media_type=f"multipart/x-mixed-replace; boundary={BOUNDARY}")

    def _authorised(self, request: Request) -> Response | None:
        """None when the request carries the configured token, else the refusal."""
        if self.c.token is None:
            return JSONResponse({"error": "read-only console: no web.token_file configured"}, 403, headers=HEADERS)
        given = request.headers.get("authorization", "")
        want = ("Bearer " + self.c.token).encode()
        if not hmac.compare_digest(given.encode("utf-8", "replace"), want):
            return JSONResponse({"error": "missing or wrong token"}, 401, headers=HEADERS)
        if self.c.zones is None:
            return JSONResponse({"error": "this job has no zones"}, 404, headers=HEADERS)
        return None

    async def set_active(self, request: Request) -> Response:
        refused = self._authorised(request)
        if refused is not None:
            return refused
        body = await _json_body(request)
        names = body.get("zones") if isinstance(body, dict) else None
        known = self.c.zone_names()
        if not isinstance(names, list) or not all(isinstance(n, str) and n in known for n in names):
            return JSONResponse({"error": f"expected {{\"zones\": [names]}} with names among {known}"}, 400,
                                headers=HEADERS)
        try:
            self.c.set_active(list(dict.fromkeys(names)))
        except InputError as exc:  # the zone consumer's own check
            return JSONResponse({"error": str(exc)}, 400, headers=HEADERS)
        return JSONResponse({"active": names}, headers=HEADERS)

    async def reset(self, request: Request) -> Response:
        refused = self._authorised(request)
        if refused is not None:
            return refused
        zone = request.path_params["zone"]
        if zone not in self.c.zone_names():
            return JSONResponse({"error": f"unknown zone {zone!r}"}, 404, headers=HEADERS)
        if not self.c.reset_interlock(zone):
            return JSONResponse({"error": f"zone {zone!r}: the restart interlock does not hold it"}, 409,
                                headers=HEADERS)
        return JSONResponse({"reset": zone}, headers=HEADERS)


async def _json_body(request: Request) -> Any:
    """The request's JSON body (at most :data:`MAX_BODY` bytes), None when too large or not JSON."""
    data = b""
    async for chunk in request.stream():
        data += chunk
        if len(data) > MAX_BODY:
            return None
    try:
        return json.loads(data)
    except ValueError:
        return None


async def _push_states(websocket: WebSocket, console: WebConsumer) -> None:
    """Send the newest state, then again after each frame, until the console closes or the client leaves."""
    hub, last, woken = console.hub, -1, True
    while not hub.closed.is_set():
        event = hub.event
        seq, st = console.state()
        if st is not None and (seq != last or not woken):  # a new frame, or the heartbeat without one
            await websocket.send_text(_dumps(st))
            last = seq
        try:
            await asyncio.wait_for(event.wait(), HEARTBEAT_S)
            woken = True
        except asyncio.TimeoutError:
            woken = False
    await websocket.close(code=1001)  # going away: the job ended


async def _mjpeg(console: WebConsumer, feed: Any) -> AsyncIterator[bytes]:
    """The multipart parts of one video client: a new part per new frame, at most web.video_fps per second."""
    hub, loop, last = console.hub, asyncio.get_running_loop(), -1
    period = 1.0 / console.cfg.video_fps
    yield FIRST_BOUNDARY
    while not hub.closed.is_set():
        event = hub.event
        if feed.seq != last:
            got = await asyncio.to_thread(feed.jpeg)
            if got is not None:
                last, t_next = got[0], loop.time() + period
                yield mjpeg_part(got[1])
                await asyncio.sleep(max(0.0, t_next - loop.time()))
                continue
        await event.wait()


class _ClientStream(StreamingResponse):
    """A streaming response that gives its client's place back when it ends, however it ends (also when the
    client left before the first part, when the body generator never started)."""

    def __init__(self, hub: Any, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._hub = hub

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        try:
            await super().__call__(scope, receive, send)
        finally:
            self._hub.leave()


LOOPBACK_NAMES = ["127.0.0.1", "localhost"]


def build_app(console: WebConsumer, addr: Address | None = None) -> Starlette:
    """The starlette application of one console. Bound to 127.0.0.1, requests must name 127.0.0.1 or localhost
    as their Host (400 otherwise): a web page elsewhere cannot read the console through DNS rebinding."""
    h = _Handlers(console)

    @contextlib.asynccontextmanager
    async def lifespan(app: Starlette) -> AsyncIterator[None]:
        console.hub.bind(asyncio.get_running_loop())
        yield

    routes = [Route("/", h.page), Route("/static/{name}", h.static), Route("/api/state", h.state),
              Route("/api/scene", h.scene), Route("/api/events", h.events), Route("/metrics", h.metrics),
              Route("/video/{camera}", h.video), WebSocketRoute("/ws", h.ws),
              Route("/api/zones/active", h.set_active, methods=["POST"]),
              Route("/api/zones/{zone}/reset", h.reset, methods=["POST"])]
    middleware = ([Middleware(TrustedHostMiddleware, allowed_hosts=LOOPBACK_NAMES)]
                  if addr is not None and addr.host in LOOPBACK_NAMES else [])
    return Starlette(routes=routes, lifespan=lifespan, middleware=middleware)


class WebServer:
    """uvicorn serving :func:`build_app` in a daemon thread; ``start`` returns once it accepts connections."""

    def __init__(self, console: WebConsumer, addr: Address) -> None:
        self.addr = addr
        self.sock = listen(addr)
        self.port = int(self.sock.getsockname()[1])
        self.url = addr.url(self.port)
        config = uvicorn.Config(build_app(console, addr), log_level="warning", access_log=False, lifespan="on",
                                ws=_WS, timeout_graceful_shutdown=2, ws_ping_interval=None)
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self._run, name="occpos-web", daemon=True)
        self.error: BaseException | None = None

    def _run(self) -> None:
        try:
            self.server.run(sockets=[self.sock])
        except BaseException as exc:  # noqa: BLE001 - reported by start()/stop()
            self.error = exc

    def start(self) -> None:
        self.thread.start()
        waited = 0.0
        while not self.server.started and self.thread.is_alive() and waited < START_TIMEOUT_S:
            self.thread.join(0.02)
            waited += 0.02
        if not self.server.started:
            self.stop()
            raise SourceError(f"--web {self.addr.host}:{self.addr.port}: the web server did not start "
                              f"({self.error or 'timeout'})")

    def stop(self) -> None:
        self.server.should_exit = True
        self.thread.join(5.0)
        self.sock.close()

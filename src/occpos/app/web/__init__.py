"""The live operator console: ``--web HOST:PORT`` on ``occpos track`` and ``occpos aggregate`` (docs/console.md).

The job thread hands every :class:`~occpos.app.live.LiveFrame` to a :class:`~occpos.app.web.consumer.WebConsumer`
(``update``: builds an immutable snapshot under a lock, updates the Prometheus metrics and wakes the pushers);
uvicorn serves the starlette app (:mod:`occpos.app.web.server`) from its own thread and event loop and reads only
the latest snapshot. Endpoints: ``/`` (the page, package data: no CDN), ``/api/state`` (``occpos-state/1``),
``/api/scene`` (cameras, zones, floor extent), ``/api/events``, ``/ws`` (the state pushed per frame; a slow client
gets the newest state, never a queue), ``/metrics`` (Prometheus), ``/video/CAMERA`` (MJPEG with the overlay) and
token-protected writes (active zone set, interlock reset).
"""

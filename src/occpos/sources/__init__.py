"""Frame sources: video files, image folders/globs, webcams, RTSP/HTTP streams behind one interface.

>>> from occpos.sources import open_source
>>> with open_source("video.avi") as src:          # doctest: +SKIP
...     for frame in src:                            # Frame(index, time, image (H, W, 3) BGR, source)
...         ...

See :func:`open_source` (``occpos.sources.factory``) for the source specs and options, and
:mod:`occpos.sources.base` for the queueing policy (files never drop frames; live sources drop the oldest).
"""

from occpos.sources.base import Frame, FrameSource, SourceStats
from occpos.sources.factory import open_source

__all__ = ["Frame", "FrameSource", "SourceStats", "open_source"]

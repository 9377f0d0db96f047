"""Per-track person height: the thesis' sliding-window variance filter (sec. 4.6, eq. 4.5).

Each frame where the person is fully visible and upright gives one measurement
(:meth:`PositionEstimator.measure_height`). The filter keeps the last ``k`` accepted measurements (a fixed-size
list, the newest appended, the oldest dropped: thesis Figure 4.14); when the list is full and its standard
deviation is below ``max_std``, its mean (eq. 4.5) becomes the person's height with standard deviation
``max(std / sqrt(k), min_sigma)``. Measurements outside ``[min_height, max_height]`` (crouching, bending, bad
detections) are rejected and never enter the list. Until a height is known the population default and its
larger uncertainty are reported. A known height is kept until a newer consistent window replaces it.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from occpos.config import HeightConfig


class HeightFilter:
    """``update(measurement)`` each frame (None = no measurement); read ``height``, ``sigma``, ``known``.

    Attributes:
        height: current height estimate (m): the accepted window mean, else the default.
        sigma: its standard deviation (m).
        known: True once a window was accepted.
        n_accepted, n_rejected: measurements that entered the list / were rejected as out of range.
    """

    def __init__(self, cfg: HeightConfig | None = None) -> None:
        self.cfg = cfg if cfg is not None else HeightConfig()
        if self.cfg.window < 2:
            from occpos.errors import InputError

            raise InputError(f"height.window: expected at least 2 frames, got {self.cfg.window}")
        self._values: deque[float] = deque(maxlen=int(self.cfg.window))
        self.height = float(self.cfg.default)
        self.sigma = float(self.cfg.default_sigma)
        self.known = False
        self.n_accepted = 0
        self.n_rejected = 0

    @property
    def values(self) -> list[float]:
        """The current sliding list (oldest first)."""
        return list(self._values)

    def update(self, measurement: float | None) -> None:
        """Add one measurement (m) or None; out-of-range values are rejected."""
        if measurement is None:
            return
        m = float(measurement)
        if not math.isfinite(m) or not self.cfg.min_height <= m <= self.cfg.max_height:
            self.n_rejected += 1
            return
        self._values.append(m)
        self.n_accepted += 1
        if len(self._values) < self._values.maxlen:
            return
        arr = np.fromiter(self._values, dtype=np.float64)
        std = float(arr.std(ddof=1))
        if std < self.cfg.max_std:
            # eq. 4.5: the mean of the k values; its standard error, floored (a window is not independent data)
            self.height = float(arr.mean())
            self.sigma = max(std / math.sqrt(arr.size), float(self.cfg.min_sigma))
            self.known = True

    def state(self) -> tuple[float, float, bool]:
        """(height m, sigma m, known)."""
        return self.height, self.sigma, self.known

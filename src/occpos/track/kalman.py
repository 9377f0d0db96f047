"""Constant-velocity Kalman filter in floor metres (filterpy), with variable time steps.

State ``x = (x, y, vx, vy)`` in m and m/s; measurement ``z = (x, y)`` in m with ``H = [I 0]``.

Motion model (piecewise white acceleration, Bar-Shalom "Estimation with Applications to Tracking", sec. 6.3.2;
filterpy's ``Q_discrete_white_noise``): per axis ``F = [[1, dt], [0, 1]]`` and, with ``q`` the acceleration
standard deviation (``TrackConfig.process_noise``, m/s^2)::

    Q = q^2 [[dt^4/4, dt^3/2],
             [dt^3/2, dt^2  ]]

The measurement covariance ``R`` is the estimate's own 2x2 covariance (per detection, per frame).

Two implementations of the same filter: :class:`TrackFilter` (one track, filterpy's ``KalmanFilter``: the tested
reference) and :class:`KalmanBank` (every track of a tracker at once, the same equations batched over
``(T, 4)`` states and ``(T, 4, 4)`` covariances in float64; tests/track/test_kalman.py checks it against
filterpy to 1e-9). The tracker uses the bank: per-track filterpy calls were ~0.75 ms of a 10-person fused frame.

Time steps are guarded (defence in depth: readers validate times first): a target time that is not finite leaves
the state unchanged, and a step longer than :data:`MAX_PREDICT_DT` is cut to it (``time = 1e308`` raised
OverflowError in ``dt ** 4``).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])  # z = H x: the filter observes position only
_I4 = np.eye(4)
# where the three blocks of Q (position-position, position-velocity, velocity-velocity) sit in the (4, 4) matrix
_QPP = np.diag([1.0, 1.0, 0.0, 0.0])
_QPV = np.eye(4, k=2) + np.eye(4, k=-2)
_QPV_UPPER = np.eye(4, k=2)  # where dt sits in F
_QVV = np.diag([0.0, 0.0, 1.0, 1.0])

# Initial velocity standard deviation of a new track: adults' comfortable gait speed is 1.3-1.5 m/s and their
# maximum (fast) gait speed ~1.8-2.5 m/s (Bohannon 1997, Age Ageing 26:15-19), so 2 m/s covers a person entering
# at any walking speed in any direction. Tentative tracks are filtered, so a track is confirmed with the velocity
# its tentative hits give; the prior only shrinks it towards 0 (1.5 m/s -> 2 m/s, people entering at 1.5 m/s,
# 0.05 m noise, 200 seeds: mean velocity error at confirmation 0.45 -> 0.42 m/s, position 0.059 -> 0.057 m).
INIT_SPEED_SIGMA = 2.0  # m/s

# Longest prediction step (s): a track coasts track.max_coast (default 2 s) before it is deleted, so an hour is
# far beyond any real step; it keeps dt^4 q^2 / 4 finite (~1e14 m^2 at q = 1 m/s^2) whatever time comes in.
MAX_PREDICT_DT = 3600.0


def _step(dt: float) -> float:
    """A scalar step ``dt`` (s) cut to :data:`MAX_PREDICT_DT`; 0 (no prediction) when not finite."""
    return min(dt, MAX_PREDICT_DT) if math.isfinite(dt) else 0.0


@lru_cache(maxsize=256)
def transition(dt: float) -> np.ndarray:
    """(4, 4) state transition of the constant-velocity model over ``dt`` seconds (cached, read-only: the
    frame period repeats, and building it per track and frame was a measurable share of the fusion core)."""
    F = np.eye(4)
    F[0, 2] = F[1, 3] = dt  # x' = x + vx dt, y' = y + vy dt
    F.flags.writeable = False
    return F


@lru_cache(maxsize=256)
def process_noise(dt: float, accel_sigma: float) -> np.ndarray:
    """(4, 4) discrete white-acceleration noise over ``dt`` s for ``accel_sigma`` m/s^2, state (x, y, vx, vy)
    (cached per (dt, accel_sigma), read-only)."""
    if dt <= 0:
        Q = np.zeros((4, 4))
    else:
        # order_by_dim=False lays the blocks out as (x, y, vx, vy) instead of (x, vx, y, vy)
        Q = Q_discrete_white_noise(dim=2, dt=dt, var=accel_sigma ** 2, block_size=2, order_by_dim=False)
    Q.flags.writeable = False
    return Q


class TrackFilter:
    """One track's Kalman filter (a thin wrapper around :class:`filterpy.kalman.KalmanFilter`).

    Attributes:
        kf: the filterpy filter; ``kf.x`` (4, 1), ``kf.P`` (4, 4).
        time: time (s) the state refers to.
        accel_sigma: white-acceleration standard deviation (m/s^2).
    """

    def __init__(self, xy: np.ndarray, cov: np.ndarray, time: float, accel_sigma: float,
                 speed_sigma: float = INIT_SPEED_SIGMA) -> None:
        self.kf = KalmanFilter(dim_x=4, dim_z=2)
        self.kf.x = np.array([[xy[0]], [xy[1]], [0.0], [0.0]], dtype=float)
        P = np.zeros((4, 4))
        P[:2, :2] = np.asarray(cov, float)  # position: as uncertain as the first measurement
        P[2, 2] = P[3, 3] = speed_sigma ** 2  # velocity: unknown, bounded by walking speed
        self.kf.P = P
        self.kf.H = H.copy()
        self.time = float(time)
        self.accel_sigma = float(accel_sigma)

    @property
    def x(self) -> np.ndarray:
        """(4,) state (x, y, vx, vy)."""
        return self.kf.x[:, 0].copy()

    @property
    def P(self) -> np.ndarray:
        """(4, 4) state covariance."""
        return self.kf.P.copy()

    def predict_to(self, time: float) -> None:
        """Propagate the state to ``time`` (s); a step of dt <= 0 leaves it unchanged."""
        dt = _step(float(time) - self.time)
        if dt > 0:
            # x = F x ; P = F P F^T + Q   (filterpy predict)
            self.kf.predict(F=transition(dt), Q=process_noise(dt, self.accel_sigma))
            self.time = float(time)

    def innovation_cov(self, R: np.ndarray) -> np.ndarray:
        """(2, 2) S = H P H^T + R for a measurement covariance ``R`` (2, 2)."""
        return self.kf.P[:2, :2] + np.asarray(R, float)

    def update(self, xy: np.ndarray, R: np.ndarray) -> None:
        """Fold in a position measurement ``xy`` (2,) m with covariance ``R`` (2, 2) m^2.

        filterpy: y = z - H x ; S = H P H^T + R ; K = P H^T S^-1 ; x = x + K y ;
        P = (I - K H) P (I - K H)^T + K R K^T (Joseph form, stays symmetric positive definite).
        """
        self.kf.update(np.asarray(xy, float).reshape(2, 1), R=np.asarray(R, float))


class KalmanBank:
    """The constant-velocity filters of many tracks, batched (same equations as :class:`TrackFilter`).

    Row ``k`` is one track: ``x`` (T, 4) states (x, y, vx, vy) m, m/s; ``P`` (T, 4, 4) covariances; ``time``
    (T,) s the state refers to. The owner keeps its track list aligned with the rows (:meth:`select`,
    :meth:`add`).
    """

    def __init__(self, accel_sigma: float, speed_sigma: float = INIT_SPEED_SIGMA) -> None:
        self.accel_sigma = float(accel_sigma)
        self.speed_sigma = float(speed_sigma)
        self.x = np.zeros((0, 4))
        self.P = np.zeros((0, 4, 4))
        self.time = np.zeros(0)

    def __len__(self) -> int:
        return len(self.x)

    def add(self, xy: np.ndarray, cov: np.ndarray, time: float) -> None:
        """Append new tracks: (M, 2) positions m, (M, 2, 2) their covariances m^2, all at ``time`` s; velocity 0
        with variance ``speed_sigma^2`` (as :class:`TrackFilter`)."""
        m = len(xy)
        if m == 0:
            return
        x = np.zeros((m, 4))
        x[:, :2] = xy
        P = np.zeros((m, 4, 4))
        P[:, :2, :2] = cov
        P[:, 2, 2] = P[:, 3, 3] = self.speed_sigma ** 2
        self.x = np.concatenate([self.x, x])
        self.P = np.concatenate([self.P, P])
        self.time = np.concatenate([self.time, np.full(m, float(time))])

    def select(self, rows: np.ndarray) -> None:
        """Keep only ``rows`` (int indices, in the order given)."""
        self.x, self.P, self.time = self.x[rows], self.P[rows], self.time[rows]

    def predict_to(self, time: float) -> None:
        """Propagate every row to ``time`` s (rows with dt <= 0 stay unchanged; dt cut to MAX_PREDICT_DT; a
        non-finite ``time`` changes nothing): x = F x, P = F P F^T + Q."""
        if not math.isfinite(time):
            return
        dt = np.minimum(float(time) - self.time, MAX_PREDICT_DT)                  # (T,)
        move = dt > 0
        if not move.any():
            return
        if not move.all():
            rows = np.flatnonzero(move)
            x, P = self._predict(self.x[rows], self.P[rows], dt[rows])
            self.x[rows], self.P[rows] = x, P
            self.time[rows] = float(time)
            return
        self.x, self.P = self._predict(self.x, self.P, dt)
        self.time = np.full(len(dt), float(time))

    def _predict(self, x: np.ndarray, P: np.ndarray, dt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n, 4), (n, 4, 4), (n,) s -> predicted (n, 4), (n, 4, 4)."""
        q2 = self.accel_sigma ** 2
        if (dt == dt[0]).all():  # the usual case: every track was at the previous frame's time (one F, Q)
            d = float(dt[0])
            F = _I4 + d * _QPV_UPPER
            Q = q2 * (0.25 * d ** 4 * _QPP + 0.5 * d ** 3 * _QPV + d ** 2 * _QVV)
            return x @ F.T, F @ P @ F.T + Q
        F = np.broadcast_to(_I4, (len(dt), 4, 4)).copy()
        F[:, 0, 2] = F[:, 1, 3] = dt
        x = x.copy()
        x[:, :2] += dt[:, None] * x[:, 2:]
        Q = (q2 * 0.25 * dt ** 4)[:, None, None] * _QPP + (q2 * 0.5 * dt ** 3)[:, None, None] * _QPV \
            + (q2 * dt ** 2)[:, None, None] * _QVV                               # Q blocks (module docstring)
        return x, F @ P @ F.transpose(0, 2, 1) + Q

    def update(self, rows: np.ndarray, z: np.ndarray, R: np.ndarray) -> None:
        """Fold position measurements into ``rows`` (M,) (distinct): ``z`` (M, 2) m, ``R`` (M, 2, 2) m^2.

        filterpy's update, batched: y = z - H x ; S = H P H^T + R ; K = P H^T S^-1 ; x = x + K y ;
        P = (I - K H) P (I - K H)^T + K R K^T (Joseph form).
        """
        if len(rows) == 0:
            return
        x, P = self.x[rows], self.P[rows]
        y = z - x[:, :2]                                                           # (M, 2)
        PHT = P[:, :, :2]                                                          # (M, 4, 2) = P H^T
        S = PHT[:, :2, :] + R                                                      # (M, 2, 2)
        a, b, c, d = S[:, 0, 0], S[:, 0, 1], S[:, 1, 0], S[:, 1, 1]
        det = a * d - b * c
        SI = np.stack([d, -b, -c, a], axis=1).reshape(-1, 2, 2) / det[:, None, None]  # closed-form 2x2 inverse
        K = PHT @ SI                                                               # (M, 4, 2)
        x = x + np.einsum("mij,mj->mi", K, y)
        I_KH = _I4 - K @ H                                                         # (M, 4, 4)
        P = I_KH @ P @ I_KH.transpose(0, 2, 1) + K @ R @ K.transpose(0, 2, 1)
        self.x[rows], self.P[rows] = x, P

    def reset(self, rows: np.ndarray, xy: np.ndarray, cov: np.ndarray, time: float) -> None:
        """Restart the motion of ``rows`` (M,) at positions ``xy`` (M, 2) m with covariances ``cov`` (M, 2, 2) m^2 at
        ``time`` s: velocity 0 with variance ``speed_sigma^2``, as a new row (:meth:`add`)."""
        if len(rows) == 0:
            return
        self.x[rows] = 0.0
        self.x[rows, :2] = xy
        self.P[rows] = 0.0
        self.P[rows, :2, :2] = cov
        self.P[rows, 2, 2] = self.P[rows, 3, 3] = self.speed_sigma ** 2
        self.time[rows] = float(time)

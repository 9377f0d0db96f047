"""The separation rule of one frame, for every person and zone at once (issue 14, "Decision").

For person i and zone z: d = distance from the position to the polygon (0 inside), u = unit vector toward the
nearest polygon point, sigma_d = sqrt(u^T Sigma u) from the position covariance (d = 0: the largest standard
deviation, sqrt(lambda_max(Sigma)), since every direction is as near), Z = Phi^-1(confidence) * sigma_d and
S = K * (response_time + stop_time) + C (ISO 13855; per zone the ISO/TS 15066 S_p when a machine speed is given,
:attr:`occpos.zones.spec.ZoneFile.separations`). The margin is d - Z - S:

* protective if margin <= 0 for any person;
* warning if margin <= warning_margin for any person;
* clear otherwise (and with nobody tracked);
* fault for a moving zone without a machine pose at the frame time (:mod:`occpos.zones.motion`; reason
  'machine pose ...', margins NaN).

Coasting (predicted) positions count like measured ones, with their grown covariance. A moving zone's polygon is
placed by the machine pose at the frame time before the distances are taken.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from occpos.zones.geometry import PolygonSet, nearest
from occpos.zones.motion import PoseSource, open_source
from occpos.zones.spec import ZoneFile

PROTECTIVE, WARNING, CLEAR, FAULT = "protective", "warning", "clear", "fault"


@dataclass(frozen=True)
class People:
    """One frame's tracked people: ``track_id`` (P,) int, ``xy`` (P, 2) m, ``cov`` (P, 2, 2) m^2 of (x, y),
    ``predicted`` (P,) bool (coasting without a detection)."""

    track_id: np.ndarray
    xy: np.ndarray
    cov: np.ndarray
    predicted: np.ndarray

    @classmethod
    def empty(cls) -> People:
        return cls(np.zeros(0, int), np.zeros((0, 2)), np.zeros((0, 2, 2)), np.zeros(0, bool))


@dataclass(frozen=True)
class Measure:
    """The rule's quantities of one frame: ``d``, ``sigma_d``, ``margin`` (P, Zn) m (margin = d - Z - S);
    per zone ``worst`` (Zn,) the person index with the smallest margin (-1 with nobody), ``min_margin`` (Zn,) m
    (+inf with nobody) and ``raw`` (Zn,) the state the rule gives before the restart interlock."""

    people: People
    d: np.ndarray
    sigma_d: np.ndarray
    margin: np.ndarray
    worst: np.ndarray
    min_margin: np.ndarray
    raw: list[str]
    faults: list[str] = field(default_factory=list)   # (Zn,) why a zone's raw state is fault ('' otherwise)


def sigma_along(cov: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(P, 2, 2) m^2 covariances and (P, Zn, 2) unit vectors -> (P, Zn) m, sqrt(u^T Sigma u); where u is NaN,
    sqrt of the largest eigenvalue of Sigma (the worst direction)."""
    cxx, cxy, cyy = cov[:, 0, 0, None], cov[:, 0, 1, None], cov[:, 1, 1, None]
    ux, uy = u[..., 0], u[..., 1]
    along = ux * ux * cxx + 2.0 * ux * uy * cxy + uy * uy * cyy
    lam_max = 0.5 * (cxx + cyy) + np.sqrt(0.25 * (cxx - cyy) ** 2 + cxy * cxy)
    var = np.where(np.isnan(along), lam_max, along)
    return np.sqrt(np.maximum(var, 0.0))                            # rounding can give -1e-20


class SeparationRule:
    """The rule of the module docstring for the zones of one :class:`ZoneFile` (geometry packed once)."""

    def __init__(self, zf: ZoneFile) -> None:
        self.polygons = PolygonSet.from_polygons([z.polygon for z in zf.zones])  # world, or machine frame
        self.separation = zf.separations                             # (Zn,) S (S_p with machine terms), m
        self.z_factor = zf.z_factor                                  # Phi^-1(confidence)
        self.warning = np.array([z.warning_margin for z in zf.zones])  # (Zn,) m
        self.moving: dict[int, PoseSource] = {z: open_source(zone.moving, zf.max_age)
                                              for z, zone in enumerate(zf.zones) if zone.moving is not None}

    def placed(self, time: float | None) -> tuple[PolygonSet, list[str]]:
        """The polygons at frame ``time`` s and per zone why it has no pose ('' when placed or fixed)."""
        faults = [""] * len(self.warning)
        if not self.moving:
            return self.polygons, faults
        poses = np.zeros((len(self.warning), 3))
        for z, source in self.moving.items():        # one lookup per moving zone, not per vertex
            pose, why = source.pose_at(time) if time is not None else (None, "machine pose: no frame time")
            if pose is None:
                faults[z] = why
            else:
                poses[z] = pose
        return self.polygons.placed(poses), faults

    def measure(self, people: People, time: float | None = None) -> Measure:
        """One frame's people (at capture ``time`` s, which places moving zones) -> :class:`Measure`
        (vectorised over people x zones x edges)."""
        polygons, faults = self.placed(time)
        near = nearest(polygons, people.xy)
        sigma = sigma_along(people.cov, near.u)
        margin = near.d - self.z_factor * sigma - self.separation     # d - Z - S, (P, Zn)
        lost = np.array([bool(f) for f in faults])
        margin[:, lost] = np.nan
        n_zones = len(self.warning)
        if len(people.xy):
            worst = np.where(lost, -1, np.argmin(np.where(lost, 0.0, margin), axis=0))
            min_margin = np.where(lost, np.nan, margin[np.maximum(worst, 0), np.arange(n_zones)])
        else:
            worst, min_margin = np.full(n_zones, -1), np.where(lost, np.nan, np.inf)
        raw = np.where(min_margin <= 0, PROTECTIVE, np.where(min_margin <= self.warning, WARNING, CLEAR))
        raw = np.where(lost, FAULT, raw)
        return Measure(people, near.d, sigma, margin, worst, min_margin, raw.tolist(), faults)

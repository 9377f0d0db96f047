"""3D COCO-17 keypoints of simulated people: a per-person body (heights, widths) posed by heading and gait.

Body frame: ``forward = (cos h, sin h)``, ``left = (-sin h, cos h)`` (the person's own left), z up. Each keypoint
sits at ``ratio_k * height`` above the floor, ``lateral_k`` to the left and ``forward_k`` ahead of the body
centre (the truth position). Walking swings ankles and knees fore-aft in antiphase (amplitude stride / 4: a
stance foot travels half a stride, i.e. one step, relative to the pelvis), lifts the swinging foot, and swings
the arms opposite to the legs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from occpos.pose.schema import NUM_KEYPOINTS

# Height ratios (keypoint height / standing height) used when occpos.estimate.body is absent or incomplete.
# Sources (GUIDE section 3): Drillis & Contini / Winter segment table: ankle 0.039, knee 0.285, hip 0.530,
# wrist 0.485, elbow 0.630, shoulder 0.818, eye 0.936; ears from thesis Table 4.2 (170.8 / 186.7 = 0.915);
# nose between eye and mouth (~0.925, Drillis & Contini chin 0.87, eye 0.936).
FALLBACK_RATIOS = np.array([
    0.925, 0.936, 0.936, 0.915, 0.915,   # nose, eyes, ears
    0.818, 0.818, 0.630, 0.630, 0.485, 0.485,   # shoulders, elbows, wrists
    0.530, 0.530, 0.285, 0.285, 0.039, 0.039,   # hips, knees, ankles
])
# Lateral offsets (m, + = person's left) for a 1.75 m adult: biacromial width ~0.39 m, hip-joint spacing ~0.18 m,
# interpupillary ~0.063 m, head breadth ~0.15 m (Winter, Biomechanics and Motor Control of Human Movement, 2009,
# anthropometric tables; rounded). Arms hang just outside the shoulders.
LATERAL = np.array([
    0.0, 0.032, -0.032, 0.075, -0.075,
    0.19, -0.19, 0.21, -0.21, 0.20, -0.20,
    0.09, -0.09, 0.09, -0.09, 0.09, -0.09,
])
# Forward offsets (m): face ahead of the head centre (nose ~0.10 m, eyes ~0.08 m); ears slightly behind.
FORWARD = np.array([
    0.10, 0.08, 0.08, -0.01, -0.01,
    0.0, 0.0, 0.0, 0.0, 0.03, 0.03,
    0.0, 0.0, 0.02, 0.02, 0.0, 0.0,
])
# Keypoint groups sharing one proportion draw (left and right together): nose, eyes, ears, shoulders, ...
GROUPS = np.array([0, 1, 1, 2, 2, 3, 3, 4, 4, 5, 5, 6, 6, 7, 7, 8, 8])
SWING_LIFT = np.array([0.0] * 13 + [0.04, 0.04, 0.08, 0.08])  # m, knee/ankle lift at mid-swing (gait data, ~)
_SIDE = np.where(LATERAL > 0, 1.0, np.where(LATERAL < 0, -1.0, 0.0))  # +1 left, -1 right, 0 centre
# Fore-aft swing gain per keypoint, in units of the ankle amplitude (stride / 4); legs +side, arms -side.
_SWING = np.array([0.0] * 5 + [0.0, 0.0, -0.3, -0.3, -0.6, -0.6, 0.0, 0.0, 0.5, 0.5, 1.0, 1.0])
NOMINAL_HEIGHT = 1.75  # m, the height the LATERAL table is written for


def default_ratios() -> np.ndarray:
    """(17,) height ratios: the ESTIMATE engineer's BodyModel.default() where available, else the table."""
    ratios = FALLBACK_RATIOS.copy()
    try:
        from occpos.estimate.body import BodyModel

        r = np.asarray(BodyModel.default().ratios, float).reshape(NUM_KEYPOINTS)
        ok = np.isfinite(r) & (r > 0) & (r < 1.1)
        ratios[ok] = r[ok]
    except Exception:  # noqa: BLE001 - module absent or not yet complete: the documented fallback
        pass
    return ratios


@dataclass
class Body:
    """One person's true body: height (m), ratios (17,), lateral (17,) m, forward (17,) m, arm_swing."""

    height: float
    ratios: np.ndarray
    lateral: np.ndarray
    forward: np.ndarray
    arm_swing: float = 1.0

    @classmethod
    def draw(cls, height: float, rng: np.random.Generator, proportion_sigma: float = 0.01,
             width_scale: float = 1.0, arm_swing: float = 1.0, base_ratios: np.ndarray | None = None) -> Body:
        """A person's body with per-group ratio variation ``N(0, proportion_sigma)`` (thesis Table 4.3 std)
        and a 5 % width variation (assumed)."""
        base = default_ratios() if base_ratios is None else np.asarray(base_ratios, float)
        dr = rng.normal(0.0, proportion_sigma, size=GROUPS.max() + 1)[GROUPS] if proportion_sigma > 0 else 0.0
        wscale = width_scale * height / NOMINAL_HEIGHT * (1.0 + (rng.normal(0.0, 0.05) if proportion_sigma > 0
                                                                 else 0.0))
        return cls(height=height, ratios=np.clip(base + dr, 0.0, 1.0), lateral=LATERAL * wscale,
                   forward=FORWARD * height / NOMINAL_HEIGHT, arm_swing=arm_swing)

    def keypoints(self, xy: np.ndarray, heading: np.ndarray, phase: np.ndarray, walking: np.ndarray,
                  stride: float | np.ndarray) -> np.ndarray:
        """(F, 2) m, (F,) rad, (F,) rad, (F,) bool, stride scalar or (F,) m -> (F, 17, 3) world keypoints (m)."""
        amp = np.where(walking, stride / 4.0, 0.0)[:, None]                      # (F, 1) m
        s = np.sin(phase)[:, None]
        c = np.cos(phase)[:, None]
        gain = np.where(_SWING < 0, _SWING * self.arm_swing, _SWING)            # (17,)
        fwd = self.forward[None, :] + amp * gain[None, :] * _SIDE[None, :] * s  # (F, 17)
        lift = np.where(walking[:, None], SWING_LIFT[None, :] * np.clip(c * _SIDE[None, :], 0.0, None), 0.0)
        z = self.ratios[None, :] * self.height + lift
        fx, fy = np.cos(heading)[:, None], np.sin(heading)[:, None]
        lx, ly = -fy, fx
        x = xy[:, 0:1] + fwd * fx + self.lateral[None, :] * lx
        y = xy[:, 1:2] + fwd * fy + self.lateral[None, :] * ly
        return np.stack([x, y, np.broadcast_to(z, x.shape)], axis=-1)

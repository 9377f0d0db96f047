import numpy as np
import pytest

from occpos.config import HeightConfig
from occpos.errors import InputError
from occpos.estimate.height import HeightFilter


def test_default_until_measured_then_interim_until_a_consistent_window():
    cfg = HeightConfig()
    f = HeightFilter(cfg)
    assert f.state() == (cfg.default, cfg.default_sigma, False) and not f.measured
    f.update(None)
    assert f.state() == (cfg.default, cfg.default_sigma, False) and not f.measured
    rng = np.random.default_rng(0)
    values = 1.83 + rng.normal(0, 0.01, cfg.window)
    sigmas = []
    for n, v in enumerate(values[:-1], start=1):
        f.update(v)
        # interim: the prior N(default, default_sigma^2) with n measurements of sigma max_std (their spread is less)
        w0, wm = 1 / cfg.default_sigma ** 2, n / cfg.max_std ** 2
        assert not f.known and f.measured
        assert f.height == pytest.approx((w0 * cfg.default + wm * values[:n].mean()) / (w0 + wm))
        sigmas.append(f.sigma)
    assert sigmas[0] == pytest.approx(1 / np.sqrt(1 / cfg.default_sigma ** 2 + 1 / cfg.max_std ** 2))
    assert np.all(np.diff(sigmas) <= 0) and min(sigmas) >= cfg.min_sigma
    f.update(values[-1])
    assert f.known
    assert f.height == pytest.approx(values.mean())
    assert f.sigma == pytest.approx(max(values.std(ddof=1) / np.sqrt(cfg.window), cfg.min_sigma))
    assert f.sigma < cfg.default_sigma


def test_noisy_window_is_not_accepted():
    cfg = HeightConfig(max_std=0.03)
    f = HeightFilter(cfg)
    rng = np.random.default_rng(1)
    vals = np.clip(1.75 + rng.normal(0, 0.10, 3 * cfg.window), 1.3, 2.1)
    for v in vals:
        f.update(float(v))
    assert not f.known and f.measured
    # the interim height takes the window's own spread (~0.1 m) as the measurement noise, not max_std
    window = vals[-cfg.window:]
    s_m = window.std(ddof=1)
    w0, wm = 1 / cfg.default_sigma ** 2, cfg.window / s_m ** 2
    assert f.height == pytest.approx((w0 * cfg.default + wm * window.mean()) / (w0 + wm))
    assert f.sigma == pytest.approx(1 / np.sqrt(w0 + wm)) and f.sigma > 0.02


def test_crouching_and_missing_measurements_are_ignored():
    cfg = HeightConfig(window=5)
    f = HeightFilter(cfg)
    for v in [1.80, 1.0, None, 1.81, 0.9, 1.79, float("nan"), 2.5, 1.80, 1.80]:
        f.update(v)
    assert f.n_rejected == 4 and f.n_accepted == 5
    assert f.known and f.height == pytest.approx(1.80, abs=0.005)
    assert all(cfg.min_height <= v <= cfg.max_height for v in f.values)


def test_known_height_is_kept_then_replaced_by_a_newer_window():
    f = HeightFilter(HeightConfig(window=4, min_sigma=0.01))
    for v in [1.70] * 4:
        f.update(v)
    assert f.height == pytest.approx(1.70) and f.sigma == pytest.approx(0.01)
    f.update(1.95)  # inconsistent window: the known height stays
    assert f.height == pytest.approx(1.70) and f.known
    for v in [1.90] * 4:
        f.update(v)
    assert f.height == pytest.approx(1.90)


def test_window_must_be_at_least_two():
    with pytest.raises(InputError, match="height.window"):
        HeightFilter(HeightConfig(window=1))


def test_body_profile_from_consistent_keypoint_heights():
    cfg = HeightConfig(window=4, profile_window=6, profile_max_std=0.03, min_sigma=0.005)
    f = HeightFilter(cfg)
    assert f.profile is None
    rng = np.random.default_rng(2)
    base = np.linspace(0.2, 1.7, 17)
    for k in range(3):  # the window is at least half full after 3 of 6
        kh = base + rng.normal(0, 0.01, 17)
        kh[7:11] = np.nan                      # arms never measured
        kh[0] = np.nan if k else kh[0]         # the nose only once: not enough samples
        kh[16] = 1.0 + 0.2 * k                 # inconsistent: std 0.2 m
        f.update(1.80, kh)
        assert (f.profile is None) == (k < 2)
    h, s = f.profile
    assert np.isnan(h[7:11]).all() and np.isnan(h[0]) and np.isnan(h[16])
    ok = np.isfinite(h)
    np.testing.assert_allclose(h[ok], base[ok], atol=0.02)
    assert np.all(s[ok] >= 0.005) and np.all(s[ok] < 0.02)
    f.update(None, base + 0.5)                 # a frame without a height measurement adds no profile sample
    np.testing.assert_allclose(f.profile[0][ok], h[ok])
    before = f.profile[0].copy()
    for _ in range(6):                         # an inconsistent window keeps the accepted heights
        f.update(1.80, base + rng.normal(0, 0.2, 17))
    np.testing.assert_allclose(f.profile[0][ok], before[ok])


def test_body_profile_off():
    f = HeightFilter(HeightConfig(profile_window=0))
    for _ in range(20):
        f.update(1.8, np.full(17, 1.0))
    assert f.profile is None and f.known

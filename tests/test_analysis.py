"""Anisotropy index and the piecewise-linear fit of the paper's eq. 10."""
import numpy as np
import pytest

from voxperm.analysis import anisotropy_fit, piecewise_linear_fit, relative_decrease, stage_anisotropy

P = np.arange(0.0, 17.0)                       # 0..16 MPa in 1 MPa stages, as the paper


def eq10(p):
    return np.where(p <= 3, 0.059 * p + 1.798, 0.001 * p + 1.961)


@pytest.mark.parametrize("seed, noise", [(s, 0.001) for s in range(5)] + [(s, 0.003) for s in range(5)])
def test_fit_recovers_eq10(seed, noise):
    """Points from eq. 10 with Gaussian noise of 0.001 and 0.003 (the paper gives AI to two
    decimals, i.e. 1/AI to ~0.003): the break is found (bootstrap p < 0.01), at 3 MPa
    exactly with the smaller noise and within one stage with the larger (the two lines
    differ by only 0.011 at 3 MPa; 5 % of noisy samples split at 2 or 4); slopes within
    0.006 and 0.0007, intercepts within 0.01, R^2 of the steep segment > 0.95."""
    rng = np.random.default_rng(seed)
    y = eq10(P) + rng.normal(0, noise, P.size)
    f = anisotropy_fit(P, y)
    if noise <= 0.001:
        assert f.breakpoint == 3.0
    else:
        assert f.breakpoint in (2.0, 3.0, 4.0)
    assert f.p_value < 0.01
    a, b = f.segments
    assert a.slope == pytest.approx(0.059, abs=0.006)
    assert a.intercept == pytest.approx(1.798, abs=0.01)
    assert b.slope == pytest.approx(0.001, abs=0.0007)
    assert b.intercept == pytest.approx(1.961, abs=0.01)
    assert a.r2 > 0.95
    assert 2.0 < f.intersection < 4.5


@pytest.mark.parametrize("seed", range(5))
def test_single_line_when_no_break(seed):
    """A noisy straight line gives one segment (the bootstrap test keeps false breaks at
    its 1 % level: 1 of 100 seeds measured; BIC alone gave 27 %)."""
    rng = np.random.default_rng(100 + seed)
    y = 0.02 * P + 1.8 + rng.normal(0, 0.003, P.size)
    f = piecewise_linear_fit(P, y)
    assert f.breakpoint is None and len(f.segments) == 1
    assert f.segments[0].slope == pytest.approx(0.02, abs=0.001)
    assert f.bic == f.bic_one_line and f.p_value >= 0.01


def test_exact_break_and_errors():
    f = piecewise_linear_fit(P, eq10(P))
    assert f.breakpoint == 3.0 and f.segments[0].r2 == pytest.approx(1.0)
    np.testing.assert_allclose(f.predict(P), eq10(P), atol=1e-12)
    with pytest.raises(ValueError, match="finite"):
        piecewise_linear_fit([0, 1, np.nan], [1, 2, 3])
    # unsorted input is sorted first; the same fit
    idx = np.random.default_rng(0).permutation(P.size)
    g = piecewise_linear_fit(P[idx], eq10(P)[idx])
    assert g.breakpoint == 3.0


def test_stage_anisotropy_paper_numbers():
    # the paper's Shenhu case at 0 MPa: kh 24.31, kv 13.72 -> AI 0.56
    s = stage_anisotropy({"x": 24.31, "y": 24.31, "z": 13.72})
    assert s["ai"] == pytest.approx(0.5644, abs=1e-4)
    assert s["inv_ai"] == pytest.approx(1 / 0.5644, rel=1e-3)
    assert np.isnan(stage_anisotropy({"x": 0, "y": 0, "z": 1})["ai"])
    with pytest.raises(ValueError, match="missing"):
        stage_anisotropy({"x": 1, "z": 1})
    d = relative_decrease([0, 3, 16], [24.31, 13.11, 12.67])
    assert d[0]["decrease"] == pytest.approx((24.31 - 13.11) / 24.31)
    assert d[1]["from_mpa"] == 3 and d[1]["to_mpa"] == 16

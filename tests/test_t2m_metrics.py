import numpy as np
import pytest

from evaluators.t2m_metrics import (
    confidence_interval,
    diversity,
    fid,
    mm_dist,
    multimodality,
    r_precision,
    replicate,
)


def test_fid_of_a_set_with_itself_is_zero(rng):
    x = rng.normal(size=(500, 16))
    assert abs(fid(x, x)) < 1e-6


def test_fid_matches_the_closed_form_for_gaussians(rng):
    d, n = 4, 200_000
    mu1, mu2 = np.array([0.0, 1.0, -1.0, 0.5]), np.array([1.0, 0.0, 0.0, 0.5])
    sd1, sd2 = np.array([1.0, 0.5, 2.0, 1.0]), np.array([0.5, 0.5, 1.0, 3.0])
    a = mu1 + sd1 * rng.standard_normal((n, d))
    b = mu2 + sd2 * rng.standard_normal((n, d))
    # diagonal covariances: |mu1 - mu2|^2 + sum (s1 - s2)^2
    expected = np.sum((mu1 - mu2) ** 2) + np.sum((sd1 - sd2) ** 2)
    assert fid(a, b) == pytest.approx(expected, rel=0.02)


def test_r_precision_of_a_perfect_matcher_is_one(rng):
    t = rng.normal(size=(96, 8))
    np.testing.assert_allclose(r_precision(t, t.copy(), rng), [1.0, 1.0, 1.0])


def test_r_precision_of_random_pairing_is_k_over_32(rng):
    t, m = rng.normal(size=(2, 32 * 300, 8))
    top = r_precision(t, m, rng)
    np.testing.assert_allclose(top, np.array([1, 2, 3]) / 32, atol=0.01)


def test_r_precision_needs_one_batch(rng):
    with pytest.raises(ValueError, match="at least 32 pairs"):
        r_precision(np.zeros((31, 4)), np.zeros((31, 4)), rng)
    with pytest.raises(ValueError, match="NaN"):
        r_precision(np.full((32, 4), np.nan), np.zeros((32, 4)), rng)


def test_mm_dist_and_diversity_on_constructed_points(rng):
    t = np.zeros((50, 3))
    m = np.zeros((50, 3))
    m[:, 0] = 2.0
    assert mm_dist(t, m) == pytest.approx(2.0)
    # two antipodal clusters on the unit circle: a pair is either 0 or 2 apart
    pts = np.repeat([[1.0, 0.0], [-1.0, 0.0]], 500, axis=0)
    div = diversity(pts, rng)
    assert 0.8 < div < 1.2  # half of the pairs cross clusters: expected 1.0
    with pytest.raises(ValueError, match="at least 300"):
        diversity(pts[:299], rng)


def test_multimodality_on_constructed_generations(rng):
    # every text has generations at exactly two points 3 apart, half each
    gen = np.zeros((100, 30, 2))
    gen[:, 15:, 0] = 3.0
    mm = multimodality(gen, rng)
    assert 1.0 < mm < 2.0  # expected 1.5 (half the pairs straddle)
    assert multimodality(np.zeros((10, 30, 4)), rng) == 0.0
    with pytest.raises(ValueError, match="at least 10 generations"):
        multimodality(np.zeros((5, 9, 2)), rng)


def test_confidence_interval_formula():
    v = [1.0, 2.0, 3.0, 4.0]
    mean, ci = confidence_interval(v)
    assert mean == 2.5
    assert ci == pytest.approx(1.96 * np.std(v) / 2.0)  # population std, sqrt(4) = 2


def test_replicate_is_reproducible():
    def metric(rng):
        return float(rng.normal())

    a, b = replicate(metric, 20, seed=3), replicate(metric, 20, seed=3)
    assert a == b and len(a["values"]) == 20
    assert replicate(metric, 20, seed=4)["mean"] != a["mean"]

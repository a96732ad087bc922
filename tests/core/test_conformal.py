import math
from fractions import Fraction

import numpy as np
import pytest
import torch
from scipy import stats

from hjcp.core.conformal import (
    certify,
    conformal_quantile,
    conformal_rank,
    coverage_distribution,
    coverage_p_value,
    nonconformity_scores,
    wilson_interval,
)


@pytest.mark.parametrize(
    "n, alpha, rank",
    [
        # (n + 1)(1 - alpha) is an integer in exact arithmetic, but not in floats:
        (9, 0.7, 3),  # 10 * (1 - 0.7) = 3.0000000000000004 in floats
        (99, 0.57, 43),  # 100 * 0.43000000000000005
        (9999, 0.57, 4300),
        (99, 0.7, 30),
        # plain cases
        (9, 0.1, 9),
        (99, 0.1, 90),
        (10, 0.1, 10),  # 11 * 0.9 = 9.9 -> 10
        (19, 0.05, 19),
        (9999, 0.06, 9400),
    ],
)
def test_rank_is_exact(n, alpha, rank):
    assert conformal_rank(n, alpha) == rank
    assert conformal_rank(n, Fraction(str(alpha))) == rank


def test_quantile_picks_the_ranked_order_statistic():
    rng = np.random.default_rng(0)
    scores = rng.permutation(np.arange(1.0, 10.0))  # n = 9; the k-th smallest is k
    assert conformal_quantile(scores, 0.7) == 3.0  # a float rank would give 4
    assert conformal_quantile(scores, 0.1) == 9.0
    assert conformal_quantile(scores, 0.5) == 5.0
    # array of alphas keeps its shape; tensors are accepted
    qs = conformal_quantile(torch.tensor(scores), np.array([[0.7, 0.5], [0.3, 0.1]]))
    assert qs.shape == (2, 2)
    assert qs.tolist() == [[3.0, 5.0], [7.0, 9.0]]


def test_quantile_agrees_with_brute_force_counting():
    # Independent definition: the smallest score s with #{s_i <= s} >= (n + 1)(1 - alpha).
    rng = np.random.default_rng(1)
    for n in (1, 5, 37, 200):
        scores = rng.exponential(size=n)
        for alpha in (0.01, 0.06, 0.1, 0.25, 0.5, 0.9):
            need = (n + 1) * (1 - Fraction(str(alpha)))
            ok = [s for s in scores if sum(scores <= s) >= need]
            expected = min(ok) if ok else math.inf
            assert conformal_quantile(scores, alpha) == expected


def test_infinite_when_rank_exceeds_n():
    assert conformal_quantile([0.5, 0.2, 0.9], 0.1) == math.inf  # ceil(4 * 0.9) = 4 > 3
    assert conformal_quantile([0.5, 0.2, 0.9], 0.25) == 0.9  # ceil(4 * 0.75) = 3
    assert conformal_quantile(np.zeros(18), 0.05) == math.inf  # ceil(19 * 0.95) = 19
    assert conformal_quantile(np.zeros(19), 0.05) == 0.0


@pytest.mark.parametrize("alpha", [0.0, 1.0, -0.1, 1.5, float("nan"), float("inf")])
def test_alpha_outside_unit_interval_raises(alpha):
    with pytest.raises(ValueError, match="alpha"):
        conformal_quantile([1.0, 2.0], alpha)


def test_empty_and_nan_scores_raise():
    with pytest.raises(ValueError, match="empty"):
        conformal_quantile([], 0.1)
    with pytest.raises(ValueError, match="NaN.*index 1"):
        conformal_quantile([1.0, float("nan"), 2.0], 0.1)
    with pytest.raises(ValueError, match="alpha"):
        conformal_quantile([1.0, 2.0], [0.1, 1.2])


def test_scores_are_one_sided():
    assert nonconformity_scores([3.0, 1.0, -2.0], [1.0, 2.0, -2.5]).tolist() == [2.0, 0.0, 0.5]
    t = nonconformity_scores(torch.tensor([3.0, 1.0]), torch.tensor([1.0, 2.0]))
    assert t.tolist() == [2.0, 0.0]


def test_lemma1_parameters_and_mean():
    d = coverage_distribution(99, 0.29)  # l = floor(100 * 0.29) = 29 exactly (28 in floats)
    assert d.args == (71, 29)
    d = coverage_distribution(9999, 0.06)
    assert d.args == (9400, 600)  # n + 1 - l = 10000 - 600
    assert d.mean() == pytest.approx(9400 / 10000)  # (n + 1 - l) / (n + 1); the paper prints n + 2
    with pytest.raises(ValueError, match="floor"):
        coverage_distribution(10, 0.05)


def test_lemma1_matches_simulated_conditional_coverage():
    # With U(0, 1) scores the coverage of q_hat given the calibration set is q_hat itself.
    rng = np.random.default_rng(2)
    n, alpha = 40, 0.1
    coverage = np.array([conformal_quantile(rng.uniform(size=n), alpha) for _ in range(4000)])
    d = coverage_distribution(n, alpha)
    ks = stats.kstest(coverage, d.cdf)
    assert ks.statistic < 1.95 / math.sqrt(len(coverage))  # the KS 0.001 critical value
    assert coverage.mean() == pytest.approx(d.mean(), abs=4 * d.std() / math.sqrt(len(coverage)))


def test_coverage_test_by_hand_when_the_coverage_is_uniform():
    # n = 1 and alpha = 0.5: l = floor(2 * 0.5) = 1, the coverage is Beta(1, 1) = U(0, 1), and a Binomial(m, U)
    # count is uniform on 0..m, so P(X <= c) = (c + 1) / (m + 1).
    for m, covered in [(4, 0), (4, 2), (9, 9), (100, 37)]:
        assert coverage_p_value(covered, m, 1, 0.5) == pytest.approx((covered + 1) / (m + 1), rel=1e-12)
    assert coverage_p_value(0, 10, 10, 0.05) == 1.0  # l = 0: q_hat = +inf covers everything
    with pytest.raises(ValueError, match="k must be an integer in"):
        coverage_p_value(11, 10, 100, 0.1)
    for n, alpha in ((0, 0.1), (2.5, 0.1), (100, 1.5), (100, float("nan"))):  # never a silent p = 1
        with pytest.raises(ValueError):
            coverage_p_value(5, 10, n, alpha)


def test_coverage_test_holds_its_level_where_a_binomial_test_does_not():
    # Simulated split conformal with U(0, 1) scores: calibrate on n, count coverage on m fresh points. Under this
    # null the p-value is (discretely) super-uniform; the binomial test at 1 - alpha ignores the calibration draw.
    rng = np.random.default_rng(7)
    n, m, alpha, runs = 500, 2000, 0.06, 3000
    q = np.array([conformal_quantile(rng.uniform(size=n), alpha) for _ in range(runs)])
    covered = rng.binomial(m, q)  # each fresh point is covered with probability q_hat itself
    p = np.array([coverage_p_value(int(c), m, n, alpha) for c in covered])
    binomial = stats.binom.cdf(covered, m, 1 - alpha)
    sd = math.sqrt(0.05 * 0.95 / runs)
    assert (p <= 0.05).mean() <= 0.05 + 3 * sd
    assert (p <= 0.05).mean() >= 0.05 - 3 * sd  # exact, so not far below its level either
    assert (binomial <= 0.05).mean() > 0.05 + 10 * sd


@pytest.mark.parametrize("n, k", [(50, 0), (50, 2), (100, 7), (1000, 31), (5000, 250), (20, 20), (1, 0)])
@pytest.mark.parametrize("delta", [0.05, 0.01])
def test_certificate_lower_bound_is_clopper_pearson(n, k, delta):
    c = certify(n, k, delta)
    assert (c.a, c.b) == (n - k, k + 1)
    assert c.mean == pytest.approx((n - k) / (n + 1))
    ci = stats.binomtest(n - k, n, alternative="greater").proportion_ci(confidence_level=1 - delta)
    assert c.lower == pytest.approx(ci.low, rel=1e-9, abs=1e-12)
    assert ci.high == 1.0


def test_certificate_rejects_bad_counts():
    with pytest.raises(ValueError, match="k must be"):
        certify(10, 11)
    with pytest.raises(ValueError, match="n \\(N_cert\\)"):
        certify(0, 0)
    with pytest.raises(ValueError, match="delta"):
        certify(10, 1, delta=1.0)


def test_wilson_interval_known_value():
    # 8 of 10: centre (8 + 1.92) / 13.84, half width 1.96 sqrt(1.6 + 0.96) / 13.84
    z = stats.norm.ppf(0.975)
    centre = (8 + z * z / 2) / (10 + z * z)
    half = z * math.sqrt(10 * 0.8 * 0.2 + z * z / 4) / (10 + z * z)
    assert wilson_interval(8, 10) == pytest.approx((centre - half, centre + half))

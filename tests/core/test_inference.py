"""The tests behind every "holds" and "no worse": known answers by hand, exact level and coverage by enumeration."""

import numpy as np
import pytest
from scipy import stats

from hjcp.core.conformal import coverage_p_value
from hjcp.core.inference import (benjamini_hochberg, coverage_test, detectable_shortfall, holm,
                                 noninferiority_p_value, paired_noninferiority)


def test_holm_and_benjamini_hochberg_by_hand():
    # sorted 0.01, 0.03, 0.04, 0.5 times 4, 3, 2, 1 = 0.04, 0.09, 0.08, 0.5; then running maximum
    assert holm([0.01, 0.04, 0.03, 0.5]).tolist() == pytest.approx([0.04, 0.09, 0.09, 0.5])
    # BH: p_(i) m / i = 0.04, 0.06, 0.0533, 0.5 from the top down by running minimum
    assert benjamini_hochberg([0.01, 0.04, 0.03, 0.5]).tolist() == pytest.approx([0.04, 0.0533333, 0.0533333, 0.5])
    assert holm([0.6, 0.7]).tolist() == [1.0, 1.0]  # capped at 1
    with pytest.raises(ValueError, match="in \\[0, 1\\]"):
        holm([0.1, 1.5])


def test_coverage_test_known_answers():
    # Two states, promised coverage 1/2, none covered: P(Bin(2, 1/2) <= 0) = 1/4.
    assert coverage_test(0, 2, 0.5) == pytest.approx(0.25)
    assert coverage_test(2, 2, 0.5) == pytest.approx(1.0)
    # With a calibration size, the null is Lemma 1's beta-binomial: the same as hjcp.core.conformal's test.
    assert coverage_test(880, 1000, 0.06, n_cal=10000) == coverage_p_value(880, 1000, 10000, 0.06)
    assert coverage_test(0, 5, 0.001, n_cal=10) == 1.0  # q_hat = +inf covers everything


@pytest.mark.parametrize("m, alpha, level", [(1000, 0.06, 0.05), (300, 0.2, 0.05 / 13), (3000, 0.01, 0.05)])
def test_detectable_shortfall_is_where_the_power_reaches_its_target(m, alpha, level):
    d = detectable_shortfall(m, alpha, level, 0.8)
    assert 0 < d < 1 - alpha
    # The rejection region is the largest count whose null probability is at most the level.
    null = stats.binom(m, 1 - alpha)
    c = int(null.ppf(level))
    while null.cdf(c) > level:
        c -= 1
    assert null.cdf(c) <= level < null.cdf(c + 1)
    assert stats.binom.cdf(c, m, 1 - alpha - d) == pytest.approx(0.8, abs=1e-6)
    assert stats.binom.cdf(c, m, 1 - alpha - d + 0.002) < 0.8
    # More states detect less: the shortfall shrinks with m.
    assert detectable_shortfall(4 * m, alpha, level, 0.8) < d


def test_detectable_shortfall_is_nan_where_nothing_can_be_rejected():
    # One state at alpha 0.2: P(X <= 0) = 0.2 > 0.05, so no count is ever rejected. Three at alpha 0.01:
    # P(X <= 0) = 0.01^3 <= 0.05, so losing every state is detected.
    assert np.isnan(detectable_shortfall(1, 0.2, 0.05))
    assert not np.isnan(detectable_shortfall(3, 0.01, 0.05))


def _pair(n, worse, better, both=0):
    a = np.zeros(n, bool)
    b = np.zeros(n, bool)
    a[:worse] = True
    b[worse:worse + better] = True
    a[worse + better:worse + better + both] = b[worse + better:worse + better + both] = True
    return a, b


def test_paired_test_counts_discordant_pairs_and_is_antisymmetric():
    a, b = _pair(1000, 3, 9, both=5)
    t = paired_noninferiority(a, b, 0.005)
    assert (t.n, t.worse, t.better) == (1000, 3, 9) and t.difference == pytest.approx(-0.006)
    assert t.low < -0.006 < t.high
    swapped = paired_noninferiority(b, a, 0.005)
    assert swapped.low == pytest.approx(-t.high, abs=2e-4) and swapped.high == pytest.approx(-t.low, abs=2e-4)
    # Concordant trials do not move the difference, only the denominator.
    assert paired_noninferiority(*_pair(1000, 3, 9, both=200), 0.005).difference == t.difference


def test_paired_test_rejects_clear_cases_and_keeps_unclear_ones():
    clear = paired_noninferiority(*_pair(1000, 0, 40), 0.005)  # the candidate is better on 40 trials, worse on none
    assert clear.p_value < 0.01 and clear.high < 0
    unclear = paired_noninferiority(*_pair(1000, 3, 3), 0.005)  # equal rates: 0.005 worse is not ruled out
    assert unclear.p_value > 0.05 and unclear.low < 0 < unclear.high
    worse = paired_noninferiority(*_pair(1000, 50, 0), 0.01)
    assert worse.p_value > 0.99 and worse.low > 0.01


def _enumerate(n, p10, p01, margin):
    """Exactly over every trinomial outcome: P(reject at 0.05) and P(the 95% interval holds p10 - p01)."""
    reject = cover = 0.0
    for worse in range(n + 1):
        for better in range(n + 1 - worse):
            prob = stats.multinomial.pmf([worse, better, n - worse - better], n, [p10, p01, 1 - p10 - p01])
            if prob < 1e-12:
                continue
            t = paired_noninferiority(*_pair(n, worse, better), margin)
            reject += prob * (t.p_value <= 0.05)
            cover += prob * (t.low <= p10 - p01 <= t.high)
    return reject, cover


@pytest.mark.parametrize("p01", [0.0, 0.2])
def test_paired_test_holds_its_level_on_the_boundary_and_its_interval_its_coverage(p01):
    """On the null's boundary, p10 - p01 = margin, the exact test rejects with probability <= 0.05 whatever
    the nuisance; the interval holds the true difference with probability >= 0.95 (both by enumeration)."""
    n, margin = 10, 0.1
    reject, cover = _enumerate(n, p01 + margin, p01, margin)
    assert reject <= 0.05
    assert cover >= 0.95


def test_intersection_union_takes_the_larger_p_value():
    a = paired_noninferiority(*_pair(500, 0, 30), 0.01)
    b = paired_noninferiority(*_pair(500, 3, 3), 0.01)
    assert noninferiority_p_value([a, b]) == max(a.p_value, b.p_value) == b.p_value


@pytest.mark.parametrize("args, message", [
    ((np.zeros(3, bool), np.zeros(4, bool), 0.01), "equal, non-empty"),
    ((np.zeros(0, bool), np.zeros(0, bool), 0.01), "equal, non-empty"),
    ((np.zeros(3, bool), np.zeros(3, bool), 1.5), "margin"),
])
def test_paired_test_names_bad_input(args, message):
    with pytest.raises(ValueError, match=message):
        paired_noninferiority(*args)

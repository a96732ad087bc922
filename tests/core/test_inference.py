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


# Where the paired test is checked, by exact enumeration (hjcp.core.inference.paired_rejection): null boundaries
# at n = 100 and 300, margins 0.005 and 0.01 (the config's), the reference's rate of being bad alone from 0.005 to
# 0.045, each in both orders (the test of the candidate, and the same test with the two swapped, the interval's
# other side); the coverage of the 95% interval at its true difference; and two alternatives where a valid test
# of that size must find the difference (the exact test's power there is 0.95 and 0.93).
NULLS = [(n, p01 + margin, p01, margin) for n in (100, 300) for margin in (0.005, 0.01) for p01 in (0.005, 0.045)]
TRUTHS = [(n, p10, p01) for n in (100, 300) for p10, p01 in ((0.005, 0.005), (0.045, 0.01), (0.01, 0.045))]
ALTERNATIVES = [((300, 0.005, 0.045, 0.01), 0.9), ((300, 0.005, 0.05, 0.005), 0.9)]


def problems(p_value, level=0.05) -> list[str]:
    """What is wrong with a paired test ``p_value(n, worse, better, margin)``: its level on the null boundaries
    (both sides), its interval's coverage (the test inverted at level / 2 on each side) and its power."""
    from hjcp.core.inference import paired_rejection

    found = []
    for n, p10, p01, margin in NULLS:
        for a, b in ((p10, p01), (p01, p10)):
            m = margin if a > b else -margin  # the boundary of "a - b >= m", from either side
            size = paired_rejection(n, a, b, m, level, p_value)
            if size > level:
                found.append(f"level {size:.4f} > {level} at n={n}, p10={a}, p01={b}, margin={m}")
    for n, p10, p01 in TRUTHS:
        d = p10 - p01
        miss = (paired_rejection(n, p10, p01, d, level / 2, p_value)
                + paired_rejection(n, p01, p10, -d, level / 2, p_value))
        if miss > level:
            found.append(f"the interval misses the true difference {d:+.3f} with probability {miss:.4f} at n={n}")
    for (n, p10, p01, margin), floor in ALTERNATIVES:
        power = paired_rejection(n, p10, p01, margin, level, p_value)
        if power < floor:
            found.append(f"power {power:.3f} < {floor} at n={n}, p10={p10}, p01={p01}, margin={margin}")
    return found


def test_the_paired_test_holds_its_level_its_interval_covers_and_it_has_power_by_enumeration():
    from hjcp.core.inference import paired_p_value

    assert problems(paired_p_value) == []


def test_the_check_of_the_paired_test_fails_a_test_that_never_rejects_and_one_that_always_does():
    never = problems(lambda n, worse, better, margin: 1.0)
    always = problems(lambda n, worse, better, margin: 0.0)
    assert never and all(p.startswith("power") for p in never)
    assert always and any(p.startswith("level") for p in always) and any("misses" in p for p in always)


def test_enumeration_by_discordant_counts_equals_the_sum_over_every_outcome():
    """paired_rejection sums the critical region count by count; here every trinomial outcome is summed by
    brute force at a small n, the same answer."""
    from hjcp.core.inference import paired_p_value, paired_rejection

    n, p10, p01, margin = 60, 0.04, 0.02, 0.01
    brute = sum(stats.multinomial.pmf([w, b, n - w - b], n, [p10, p01, 1 - p10 - p01])
                for w in range(n + 1) for b in range(n + 1 - w) if paired_p_value(n, w, b, margin) <= 0.2)
    assert paired_rejection(n, p10, p01, margin, 0.2) == pytest.approx(brute, abs=1e-9)


def test_power_sets_the_paired_trials_and_the_agreement_p_is_what_alike_controllers_reach():
    from hjcp.core.inference import agreement_p, paired_power, paired_rejection

    # At 1,000 trials and a 0.005 margin, two controllers that agree on every trial give p = 0.0425: no family of
    # more than one such comparison can reject at 0.05 after Holm.
    assert agreement_p(1000, 0.005) == pytest.approx(0.0425, abs=1e-4)
    assert agreement_p(16000, 0.005) < 0.001 + 1e-6 < 0.05 / 8
    n, power = paired_power(0.02, 0.01, 0.05 / 8, grid=[1000, 2000, 4000, 8000])
    assert power >= 0.8 and n in (1000, 2000, 4000, 8000)
    smaller = [m for m in (1000, 2000, 4000, 8000) if m < n]
    assert all(paired_rejection(m, 0.01, 0.01, 0.01, 0.05 / 8) < 0.8 for m in smaller)  # the fewest that do
    assert paired_power(0.02, 0.01, 0.05 / 8, grid=[100])[0] is None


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

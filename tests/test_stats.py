import pytest

from robustbench_sf.analysis.stats import mcnemar_exact, wilson


def test_wilson_known_values():
    lo, hi = wilson(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-3) and hi == pytest.approx(0.9433, abs=1e-3)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == pytest.approx(1.0)


def test_mcnemar_exact():
    assert mcnemar_exact(0, 0) == 1.0
    assert mcnemar_exact(6, 0) == pytest.approx(2 * 0.5 ** 6)
    assert mcnemar_exact(3, 3) == 1.0


def test_tango_interval_agrees_with_mcnemar_and_does_not_collapse_without_discordance():
    from robustbench_sf.analysis.render import points_interval
    from robustbench_sf.analysis.stats import holm, paired_difference

    z = paired_difference(60, 0, 0, 0)  # every pair concordant: not a point, about +-6 points
    assert z["diff"] == 0 and -0.1 < z["lo"] < -0.03 and 0.03 < z["hi"] < 0.1
    assert points_interval(z).startswith("0 [") and "-0]" not in points_interval(z) and "+0" not in points_interval(z)
    for b, c in ((5, 0), (6, 1), (9, 2), (3, 3), (12, 2), (0, 8)):
        d = paired_difference(40, b, c, 60 - 40 - b - c)
        asymptotic = abs(b - c) / (b + c) ** 0.5 > 1.959964  # the score test at delta = 0
        assert (d["lo"] > 0 or d["hi"] < 0) == asymptotic, (b, c, d)
        assert d["lo"] <= d["diff"] <= d["hi"]
    assert holm([0.01, 0.04, 0.03, 0.5]) == [0.04, 0.09, 0.09, 0.5]


def test_tango_score_statistic_uses_the_restricted_maximum_likelihood():
    import numpy as np
    from scipy.optimize import minimize_scalar

    from robustbench_sf.analysis.stats import _tango_z
    b, c, n, delta = 7, 2, 60, 0.2
    def nll(q):  # multinomial likelihood of (b, c, rest) with p(A only) = q + delta, p(B only) = q
        return -(b * np.log(q + delta) + c * np.log(q) + (n - b - c) * np.log(1 - 2 * q - delta))
    q = minimize_scalar(nll, bounds=(1e-9, (1 - delta) / 2 - 1e-9), method="bounded").x
    expected = (b - c - n * delta) / np.sqrt(n * (2 * q + delta * (1 - delta)))
    assert float(_tango_z(b, c, n, delta)) == pytest.approx(expected, rel=1e-4)


def test_mid_p_is_the_exact_p_less_the_observed_tables_probability():
    from scipy.stats import binom

    from robustbench_sf.analysis.stats import mcnemar_mid_p
    assert mcnemar_mid_p(0, 0) == 1.0 and mcnemar_mid_p(4, 4) == pytest.approx(1.0)
    assert mcnemar_mid_p(5, 0) == pytest.approx(mcnemar_exact(5, 0) - binom.pmf(0, 5, 0.5))
    assert mcnemar_mid_p(5, 0) < 0.05 < mcnemar_exact(5, 0)


def test_paired_interval_covers_at_least_93_percent_at_60_pairs_everywhere_on_the_grid():
    """Exact coverage (enumerating every discordant count) at n = 60, where common random numbers put
    most comparisons: few discordant pairs, often all one way."""
    from robustbench_sf.analysis.stats import exact_coverage
    grid = [0.0, 0.01, 0.03, 0.05, 0.1, 0.2, 0.3, 0.45]
    worst = min((exact_coverage(60, a, b), a, b) for a in grid for b in grid if a + b <= 0.9 and a >= b)
    assert worst[0] >= 0.93, worst


def test_plan_finds_the_smallest_n_with_the_power_and_agrees_with_simulation():
    import numpy as np

    from robustbench_sf.analysis.planning import mcnemar_power, plan
    from robustbench_sf.analysis.stats import mcnemar_exact
    out = plan(0.2, 0.3, power=0.8)
    assert 50 <= out["n"] <= 70 and out["power"] >= 0.8  # Connor's normal approximation: 57
    assert mcnemar_power(out["n"] - 5, out["p10"], out["p01"]) < 0.8
    rng = np.random.default_rng(0)
    u = rng.random((4000, out["n"]))
    a_only, b_only = (u < out["p10"]).sum(1), ((u >= out["p10"]) & (u < out["p10"] + out["p01"])).sum(1)
    simulated = np.mean([mcnemar_exact(int(x), int(y)) <= 0.05 for x, y in zip(a_only, b_only)])
    assert abs(simulated - out["power"]) < 0.03

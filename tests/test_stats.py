import pytest

from robustbench_sf.stats import mcnemar_exact, wilson


def test_wilson_known_values():
    lo, hi = wilson(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-3) and hi == pytest.approx(0.9433, abs=1e-3)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == pytest.approx(1.0)


def test_mcnemar_exact():
    assert mcnemar_exact(0, 0) == 1.0
    assert mcnemar_exact(6, 0) == pytest.approx(2 * 0.5 ** 6)
    assert mcnemar_exact(3, 3) == 1.0


def test_newcombe_paired_interval_matches_the_published_example_and_holm_steps_down():
    from robustbench_sf.stats import holm, paired_difference
    d = paired_difference(36, 12, 2, 0)  # Newcombe (1998), Table II example (a), method 10
    assert round(d["diff"], 4) == 0.2 and round(d["lo"], 4) == 0.0569 and round(d["hi"], 4) == 0.3404
    z = paired_difference(0, 0, 0, 10)
    assert z["diff"] == 0 and round(z["lo"], 4) == -0.2775 and round(z["hi"], 4) == 0.2775
    assert holm([0.01, 0.04, 0.03, 0.5]) == [0.04, 0.09, 0.09, 0.5]


def test_plan_finds_the_smallest_n_with_the_power_and_agrees_with_simulation():
    import numpy as np

    from robustbench_sf.planning import mcnemar_power, plan
    from robustbench_sf.stats import mcnemar_exact
    out = plan(0.2, 0.3, power=0.8)
    assert 50 <= out["n"] <= 70 and out["power"] >= 0.8  # Connor's normal approximation: 57
    assert mcnemar_power(out["n"] - 5, out["p10"], out["p01"]) < 0.8
    rng = np.random.default_rng(0)
    u = rng.random((4000, out["n"]))
    a_only, b_only = (u < out["p10"]).sum(1), ((u >= out["p10"]) & (u < out["p10"] + out["p01"])).sum(1)
    simulated = np.mean([mcnemar_exact(int(x), int(y)) <= 0.05 for x, y in zip(a_only, b_only)])
    assert abs(simulated - out["power"]) < 0.03

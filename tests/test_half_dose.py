"""The halving dose of a dose ladder: where the observed rates fall to half the dose-0 rate, inside
an interval from the Wilson bounds that narrows with more episodes and is open where the data do
not show the halving."""
import pytest

from robustbench_sf.analysis.half_dose import describe, first_crossing, half_dose


def test_a_falling_ladder_halves_inside_its_interval():
    ladder = [(0.0, 24, 30), (0.25, 21, 30), (0.5, 15, 30), (0.75, 8, 30), (1.0, 3, 30)]
    h = half_dose(ladder)
    assert h.target == pytest.approx(0.4)
    assert 0.5 < h.estimate < 0.75  # 50 % at 0.5, 27 % at 0.75: 40 % lies between
    assert h.low <= h.estimate <= h.high <= 1.0
    assert describe(h).startswith("halves at dose ")


def test_more_episodes_at_the_same_rates_narrow_the_interval():
    small = half_dose([(0.0, 24, 30), (0.5, 15, 30), (1.0, 3, 30)])
    large = half_dose([(0.0, 240, 300), (0.5, 150, 300), (1.0, 30, 300)])
    assert small.estimate == pytest.approx(large.estimate)
    assert large.high - large.low < small.high - small.low


def test_a_ladder_that_does_not_fall_is_not_halved_and_one_that_might_is_open_above():
    flat = half_dose([(0.0, 27, 30), (0.5, 27, 30), (1.0, 26, 30)])
    assert flat.estimate is None and flat.low is None and flat.high is None
    assert describe(flat) == "not halved within dose 1 [95 %: beyond 1]"
    edge = half_dose([(0.0, 10, 30), (0.5, 7, 30), (1.0, 6, 30)])  # 33 % -> 20 %: the bounds straddle 17 %
    assert edge.estimate is None and edge.low is not None and edge.high is None
    assert describe(edge).endswith(", beyond 1]")


def test_a_ladder_must_start_at_dose_zero_and_a_zero_rate_has_nothing_to_halve():
    with pytest.raises(ValueError):
        half_dose([(0.5, 3, 30), (1.0, 1, 30)])
    assert half_dose([(0.0, 0, 30), (1.0, 0, 30)]).estimate is None
    assert first_crossing([0.0, 1.0, 2.0], [1.0, 0.8, 0.2], 0.5) == pytest.approx(1.5)

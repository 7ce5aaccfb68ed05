"""Where success halves along a dose ladder, with an interval.

A ladder is ``[(dose, successes, n), ...]`` in dose order, its first point at dose 0. The target
is half the dose-0 rate (its point estimate; the dose-0 rate's own uncertainty is not carried).
Success between two measured doses is read as linear in the dose. The point estimate is where the
observed rates first fall to the target; the interval runs from where the Wilson 95 % *lower*
bounds first fall to it (before that dose, success is above half at every measured dose, with
95 % confidence at each) to where the *upper* bounds first do (from there on, success is below
half at that dose, with 95 % confidence). Pointwise bands, not a simultaneous band: the interval
is as wide as each dose's own interval allows, and open ("beyond") where the upper bounds never
fall to the target within the ladder.
"""
from __future__ import annotations

from dataclasses import dataclass

from robustbench_sf.analysis.stats import wilson


@dataclass(frozen=True)
class HalfDose:
    """``estimate``, ``low``, ``high``: doses (the ladder's unit) or None where the curve does not
    fall to ``target`` (a rate, 0-1) within the ladder's largest dose ``top``."""

    target: float
    estimate: float | None
    low: float | None
    high: float | None
    top: float


def first_crossing(doses: list[float], values: list[float], target: float) -> float | None:
    """The smallest dose at which the piecewise-linear curve through (doses, values) is at or
    below ``target`` (the curve starts above it), or None if it never is."""
    for i in range(1, len(doses)):
        if values[i] <= target:
            d0, d1, v0, v1 = doses[i - 1], doses[i], values[i - 1], values[i]
            if v0 <= target:  # already at the target at the previous dose
                return d0
            return d0 + (d1 - d0) * (v0 - target) / (v0 - v1)
    return None


def half_dose(points: list[tuple[float, int, int]]) -> HalfDose:
    """The halving dose of a ladder (see the module's docstring). ``points[0]`` must be dose 0."""
    if not points or points[0][0] != 0.0:
        raise ValueError("a ladder starts at dose 0")
    doses = [float(d) for d, _, _ in points]
    rates = [k / n for _, k, n in points]
    bounds = [wilson(k, n) for _, k, n in points]
    target = 0.5 * rates[0]
    if rates[0] == 0.0:  # nothing to halve
        return HalfDose(target, None, None, None, doses[-1])
    lows, highs = [lo for lo, _ in bounds], [hi for _, hi in bounds]
    lows[0] = highs[0] = rates[0]  # every curve starts at the dose-0 rate the target halves
    return HalfDose(target, first_crossing(doses, rates, target), first_crossing(doses, lows, target),
                    first_crossing(doses, highs, target), doses[-1])


def describe(h: HalfDose) -> str:
    """One phrase: "halves at dose 0.062 [95 %: 0.031, 0.089]", "halves beyond dose 0.1 [95 %: 0.071,
    beyond 0.1]" or "not halved within dose 0.1 [95 %: beyond 0.1]"."""
    def fmt(value: float | None) -> str:
        return f"{value:.3g}" if value is not None else f"beyond {h.top:g}"
    if h.estimate is None and h.low is None:
        return f"not halved within dose {h.top:g} [95 %: beyond {h.top:g}]"
    head = f"halves at dose {fmt(h.estimate)}" if h.estimate is not None else f"halves beyond dose {h.top:g}"
    return f"{head} [95 %: {fmt(h.low)}, {fmt(h.high)}]"

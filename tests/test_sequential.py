"""Evaluation that stops when the answer is known: the group sequential test keeps its false
decision rate under alpha (exactly over every sign sequence, and on simulated null sequences),
decides real differences early, stops for futility only after half the cap, and a run with
--until-decided stops, says so in its table, resumes like any run, and refuses another design."""
import shutil

import pytest
from short_tasks import SOLVABLE_TASK
from typer.testing import CliRunner

from robustbench_sf.analysis.sequential import (
    enumerated_null_probability,
    look_bounds,
    rate_confidence_sequence,
    sequential_test,
)
from robustbench_sf.cli import app
from robustbench_sf.store.results import ResultsStore

LOOKS = [10, 20, 30, 40, 50, 60]


def test_the_null_decision_probability_summed_over_every_sign_sequence_is_at_most_alpha():
    """Exact: for patterns of discordant counts at the looks, every +-1 sequence is enumerated and
    the share that crosses a look's bound is the error the test says it spent, <= alpha."""
    for discordant, fractions in (([3, 7, 10, 14, 17, 20], [k / 6 for k in range(1, 7)]), ([8, 16], [0.5, 1.0]),
                                  ([0, 0, 4, 4, 9, 15], [k / 6 for k in range(1, 7)])):
        bounds, spent = look_bounds(discordant, fractions, 0.05)
        crossed = enumerated_null_probability(discordant, bounds)
        assert abs(crossed - spent[-1]) < 1e-9 and crossed <= 0.05, (discordant, bounds)
        assert all(b <= a + 1e-12 for a, b in zip(spent[1:], spent[:-1]))  # spending only adds up


def test_false_decision_rate_stays_under_alpha_on_10000_null_sequences():
    import numpy as np
    x = np.random.default_rng(1).choice([-1, 0, 0, 1], size=(10_000, 60))  # discordance 1/2, fair signs
    decided = sum(sequential_test(row, LOOKS, 60)["decided"] is not None for row in x)
    assert decided / len(x) <= 0.05, decided


def test_the_test_decides_a_clear_difference_early_and_not_a_balanced_one():
    clear = sequential_test([1, 0] * 30, LOOKS, 60)
    assert clear["decided"] == "a" and clear["look"] < 60
    assert sequential_test([-1] * 20 + [0] * 40, LOOKS, 60)["decided"] == "b"
    assert sequential_test([1, -1] * 30, LOOKS, 60)["decided"] is None
    late = sequential_test([0, 0, 1] * 20, LOOKS, 60)  # concordant pairs carry nothing: decided later
    assert late["decided"] == "a" and late["look"] > clear["look"]
    many = sequential_test([1, 0] * 30, LOOKS, 60, comparisons=8)  # alpha / 8: needs more
    assert many["decided"] == "a" and many["look"] > clear["look"]


def test_a_decision_out_of_reach_stops_for_futility_after_half_the_cap_only():
    floor = sequential_test([0] * 60, LOOKS, 60)  # two policies at the floor: nothing to find
    assert floor["futile"] and floor["decided"] is None and floor["look"] == 30
    lo, hi = rate_confidence_sequence(30, 60)
    assert lo < 0.5 < hi and hi - lo < 0.45


UNTIL_DECIDED = ["run", "--task", SOLVABLE_TASK, "--policy", "expert", "--policy", "random", "-c", "level0",
                 "--seeds", "42", "--profile", "test", "--batch", "5", "--until-decided", "expert:random"]


@pytest.fixture(scope="module")
def decided(tmp_path_factory):
    """One --until-decided run of the expert against a random policy, capped at 30 episodes each (the
    episodes cost ~1 min, so the module's two tests of it share them): its store and its output."""
    store = tmp_path_factory.mktemp("decided") / "runs"
    res = CliRunner().invoke(app, UNTIL_DECIDED + ["--episodes", "30", "--results", str(store)])
    assert res.exit_code == 0, res.output
    return store, res.output


def test_until_decided_stops_early_and_the_table_says_why(decided):
    store, output = decided
    assert "stopped at 10 episodes per policy of 30 planned, early: expert is better" in output
    table = CliRunner().invoke(app, ["table", "--task", SOLVABLE_TASK, "--results", str(store)])
    assert "adaptive: level0: decided:expert:random" in table.output
    again = CliRunner().invoke(app, UNTIL_DECIDED + ["--episodes", "30", "--results", str(store)])  # resumable:
    assert again.exit_code == 0 and "stopped at 10 episodes per policy" in again.output  # the same decision


def test_until_decided_refuses_a_policy_that_is_not_run(tmp_path):
    res = CliRunner().invoke(app, ["run", "--task", "pick_cube", "--policy", "expert", "--profile", "test",
                                   "--results", str(tmp_path), "--until-decided", "expert:random"])
    assert res.exit_code == 2 and "needs both policies" in res.output


def test_until_decided_refuses_another_cap_on_a_cell_it_has_tested(decided, tmp_path):
    store = tmp_path / "runs"
    shutil.copytree(decided[0], store)  # the shared run's records, in a store of this test's own
    def records():
        return sorted(str(p.relative_to(store)) for p in ResultsStore(store).files())

    before = records()
    res = CliRunner().invoke(app, UNTIL_DECIDED + ["--episodes", "20", "--results", str(store)])
    assert res.exit_code == 2 and "another design on the same records is another test" in res.output, res.output
    assert before and records() == before  # refused before running anything

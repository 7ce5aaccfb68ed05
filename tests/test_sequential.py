"""Evaluation that stops when the answer is known: the paired e-process keeps its false decision
rate under alpha on null sequences (two copies of one policy), decides real differences early, and
a run with --until-decided stops, says so in its table, and resumes like any run."""
from short_tasks import SOLVABLE_TASK
from typer.testing import CliRunner

from robustbench_sf.analysis.sequential import paired_decision, paired_e_value, rate_confidence_sequence, simulate_null
from robustbench_sf.cli import app


def test_false_decision_rate_stays_under_alpha_on_10000_null_sequences():
    for look_every, pairs in ((1, 60), (10, 300)):
        out = simulate_null(sequences=10_000, max_pairs=pairs, look_every=look_every, alpha=0.05, seed=1)
        assert out["rate"] <= 0.05, out


def test_the_e_process_decides_a_clear_difference_and_not_a_balanced_one():
    assert paired_decision([1] * 12) == "a" and paired_decision([-1] * 12) == "b"
    assert paired_decision([1, -1] * 15) is None and paired_e_value([]) == 1.0
    assert paired_decision([0] * 40 + [1] * 12) == "a"  # concordant pairs neither bet nor count
    assert paired_decision([1] * 8) == "a" and paired_decision([1] * 8, comparisons=8) is None  # 35: over 20, not 160


def test_the_bet_is_predictable_so_the_e_process_is_a_martingale_under_the_null():
    """E[E_m] = 1 under H0, checked exactly by enumerating every +-1 sequence of 12 discordant pairs."""
    import itertools

    import numpy as np

    from robustbench_sf.analysis.sequential import log_e_path
    paths = np.array(list(itertools.product((1, -1), repeat=12)))
    e = np.exp(log_e_path(paths))
    assert np.allclose(e.mean(axis=0), 1.0)
    assert np.all(e[:, 0] == 1.0)  # no information before the first pair: the first bet is 0
    lo, hi = rate_confidence_sequence(30, 60)
    assert lo < 0.5 < hi and hi - lo < 0.45


def test_until_decided_stops_early_and_the_table_says_why(tmp_path):
    store = tmp_path / "runs"
    args = ["run", "--task", SOLVABLE_TASK, "--policy", "expert", "--policy", "random", "-c", "level0", "--seeds", "42",
            "--episodes", "30", "--profile", "test", "--batch", "5", "--results", str(store),
            "--until-decided", "expert:random"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "stopped at 10 episodes per policy of 30 planned, early: expert is better" in res.output
    table = CliRunner().invoke(app, ["table", "--task", SOLVABLE_TASK, "--results", str(store)])
    assert "adaptive: level0: decided:expert:random" in table.output
    again = CliRunner().invoke(app, args)  # resumable: nothing new to run, same decision
    assert again.exit_code == 0 and "stopped at 10 episodes per policy" in again.output


def test_until_decided_refuses_a_policy_that_is_not_run(tmp_path):
    res = CliRunner().invoke(app, ["run", "--task", "pick_cube", "--policy", "expert", "--profile", "test",
                                   "--results", str(tmp_path), "--until-decided", "expert:random"])
    assert res.exit_code == 2 and "needs both policies" in res.output

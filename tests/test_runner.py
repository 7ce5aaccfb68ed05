"""Runner + store: resumable after SIGKILL, identical records for 1 and 2 workers, tables from records."""
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest
from short_tasks import SHORT_TASK

from robustbench_sf.analysis.render import to_latex, to_markdown
from robustbench_sf.analysis.tables import build_table, paired_comparison
from robustbench_sf.errors import SfbenchError
from robustbench_sf.run.runner import RunSpec, run
from robustbench_sf.store.results import ResultsStore

DETERMINISTIC = ["task", "condition", "definition", "policy", "checkpoint", "seed", "episode", "success", "success_end",
                 "steps",
                 "failure", "params"]


def spec(results, **kw):
    base = dict(task=SHORT_TASK, conditions=("level0", "pos"), policies=("random",), seeds=(42, 43), episodes=2,
                profile="test", results=str(results))
    return RunSpec(**{**base, **kw})


def frame(results):
    return ResultsStore(results).read().sort_values(["condition", "seed", "episode"])[DETERMINISTIC].reset_index(
        drop=True)


def test_one_and_two_workers_give_identical_records(tmp_path):
    a = run(spec(tmp_path / "w1", episodes=1), workers=1, progress=False)  # 2 conditions x 2 seeds
    b = run(spec(tmp_path / "w2", episodes=1), workers=2, progress=False)
    assert a["ran"] == b["ran"] == 4
    pd.testing.assert_frame_equal(frame(tmp_path / "w1"), frame(tmp_path / "w2"))
    again = run(spec(tmp_path / "w1", episodes=1), workers=1, progress=False)
    assert again["ran"] == 0 and again["skipped"] == 4


def test_a_batched_two_worker_run_signalled_mid_block_resumes_to_the_uninterrupted_records(tmp_path):
    """``sfbench run --workers 2 --batch 3``, interrupted mid-block by SIGTERM, then by SIGINT
    (Ctrl-C), then by SIGKILL, each time resumed: the process and every worker end each time,
    nothing is stored twice, and the finished store's records equal an uninterrupted run's on
    every key."""
    import psutil

    sys.path.insert(0, os.path.dirname(__file__))
    policy, episodes = "faulty_policies:SlowBatchingPolicy", 5  # blocks: episodes 0-2 and 3-4
    same = dict(conditions=("level0",), policies=(policy,), episodes=episodes, seeds=(42,), batch=3)
    ref = tmp_path / "ref"
    run(spec(ref, **same), workers=1, progress=False, isolate=False)
    killed, mark = tmp_path / "killed", tmp_path / "mid-block"
    cmd = [sys.executable, "-m", "robustbench_sf.cli", "run", "--task", SHORT_TASK, "--policy", policy,
           "--condition", "level0", "--seeds", "42", "--episodes", str(episodes), "--profile", "test",
           "--workers", "2", "--batch", "3", "--results", str(killed)]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([os.path.dirname(__file__), os.getcwd()]),
           "SFBENCH_TEST_BLOCK_MARK": str(mark)}
    for sig in (signal.SIGTERM, signal.SIGINT, signal.SIGKILL):
        mark.unlink(missing_ok=True)
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env,
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # as a shell's
        parent = psutil.Process(proc.pid)  # child (a test runner's worker may ignore SIGINT, and children inherit it)
        deadline = time.time() + 180
        while time.time() < deadline and not mark.exists() and proc.poll() is None:
            time.sleep(0.02)
        assert mark.exists() and proc.poll() is None, f"{sig.name}: no worker reached the middle of a block"
        workers = parent.children(recursive=True)
        assert workers, "the run has no worker processes"
        proc.send_signal(sig)
        proc.wait(timeout=60)
        _, alive = psutil.wait_procs(workers, timeout=30)
        assert not alive, (sig.name, [p.pid for p in alive])
        assert len(list(ResultsStore(killed).files())) < episodes, f"{sig.name}: not interrupted mid-way"
    done = len(list(ResultsStore(killed).files()))
    out = run(spec(killed, **same), workers=2, progress=False)
    assert out["skipped"] == done and out["ran"] == episodes - done
    got, want = frame(killed), frame(ref)
    assert not got.duplicated(["condition", "seed", "episode"]).any()
    pd.testing.assert_frame_equal(got, want)


def test_bad_specs_fail_before_running(tmp_path):
    with pytest.raises(SfbenchError, match="unknown condition"):
        run(spec(tmp_path, conditions=("level9",)), progress=False)
    with pytest.raises(SfbenchError, match="no checkpoint for 'a2a'"):
        run(spec(tmp_path, policies=("a2a",), checkpoints={"a2a": str(tmp_path / "none.safetensors")}),
            progress=False)
    with pytest.raises(SfbenchError, match="--episodes must be positive"):
        run(spec(tmp_path, episodes=0), progress=False)
    with pytest.raises(SfbenchError, match="--batch must be positive"):
        run(spec(tmp_path, batch=0), progress=False)
    with pytest.raises(SfbenchError, match="--device must be cpu or cuda"):
        run(spec(tmp_path, device="tpu"), progress=False)
    import torch
    if not torch.cuda.is_available():
        with pytest.raises(SfbenchError, match="no CUDA device"):
            run(spec(tmp_path, device="cuda"), progress=False)
    assert not list(ResultsStore(tmp_path).files())  # nothing ran


def fake_records(tmp_path):
    store = ResultsStore(tmp_path)
    from robustbench_sf.store.results import EpisodeKey
    for policy, rates in {"a2a": {"level0": 1.0, "level1": 0.5}, "fm_dit": {"level0": 0.75, "level1": 0.0}}.items():
        for cond, rate in rates.items():
            for seed in (42, 43):
                for i in range(4):
                    store.write(EpisodeKey("close_box", cond, "d", policy, "h", seed, i),
                                {"success": i < 4 * rate, "success_end": i < 4 * rate, "steps": 10, "wall_s": 1.0})
    return store


def test_tables_come_from_records(tmp_path):
    store = fake_records(tmp_path)
    tab = build_table(store.read(), "close_box")
    rows = {p: cells for p, _, cells in tab["rows"]}
    assert rows["a2a"][0].rate == 1.0 and rows["a2a"][1].rate == 0.5 and rows["fm_dit"][0].rate == 0.75
    assert rows["a2a"][0].n == 8 and rows["a2a"][2].n == 0
    md = to_markdown(tab, ci=True)
    assert "| a2a | 6 | 100 [68-100] n=8 | 50 [22-78] n=8 |" in md
    latex = to_latex(tab)
    assert "\\textbf{100}" in latex and "\\underline{75}" in latex
    tab = build_table(store.read(), "close_box", expected=16)
    assert not tab["rows"][0][2][0].complete  # 8 of the 16 expected episodes
    latex = to_latex(tab, ci=True)
    assert "\\textbf{100}$^{*}$\\,{\\scriptsize [68--100], 8}" in latex  # rate, footnote mark, interval, n
    assert "fewer episodes than the other cells" in latex and "booktabs" in latex
    (cmp,) = [r for r in paired_comparison(store.read(), "close_box", "a2a", "fm_dit") if r["condition"] == "level1"]
    assert cmp["pairs"] == 8 and cmp["only_a"] == 4 and cmp["only_b"] == 0 and cmp["p"] == pytest.approx(0.125)


def test_latex_marks_nothing_best_in_a_saturated_column(tmp_path):
    from robustbench_sf.store.results import EpisodeKey
    store = ResultsStore(tmp_path)
    for policy in ("a2a", "fm_dit", "vita"):
        for i in range(4):
            store.write(EpisodeKey("close_box", "level0", "d", policy, "h", 42, i), {"success": True, "steps": 5})
            store.write(EpisodeKey("close_box", "level1", "d", policy, "h", 42, i),
                        {"success": policy == "a2a" or i == 0, "steps": 5})
    latex = to_latex(build_table(store.read(), "close_box"))
    assert "\\textbf{100}" in latex.split("\\midrule")[1].splitlines()[1]  # a2a best at level 1 only
    assert latex.count("\\textbf") == 1  # every row ties at 100 % at level 0: no bold there
    assert "\\underline" not in latex  # the "second" at level 1 would be every other row


def test_latency_table_from_records(tmp_path):
    from robustbench_sf.analysis.tables import latency_table
    from robustbench_sf.store.results import EpisodeKey
    store = ResultsStore(tmp_path)
    for pol, ms in (("a2a", 2.0), ("ddpm_dit", 30.0)):
        for i in range(3):
            store.write(EpisodeKey("close_box", "level0", "d", pol, "h", 42, i),
                        {"success": True, "infer_ms_mean": ms + i, "infer_ms_p90": ms + 2 * i})
    rows = {r[0]: r for r in latency_table(store.read(), "close_box")["rows"]}
    assert rows["a2a"][2] == pytest.approx(3.0) and rows["ddpm_dit"][4] == pytest.approx(31.0 / 3.0)


def test_corrupt_or_foreign_files_are_named(tmp_path):
    store = fake_records(tmp_path)
    bad = tmp_path / "close_box" / "level0" / "junk.parquet"
    bad.write_bytes(b"not parquet")
    with pytest.raises(SfbenchError, match="corrupt results file .*junk.parquet"):
        store.read()
    bad.unlink()
    pd.DataFrame({"x": [1]}).to_parquet(bad)
    with pytest.raises(SfbenchError, match="junk.parquet is not an sfbench episode record"):
        store.read()


def test_a_shipped_checkpoint_is_checked_against_the_planned_hash(tmp_path):
    from robustbench_sf.run.ray_backend import materialise_checkpoint
    from robustbench_sf.train.checkpoint import file_hash
    src = tmp_path / "w.safetensors"
    src.write_bytes(b"weights")
    path = materialise_checkpoint(src.read_bytes(), file_hash(src), tmp_path / "cache")
    assert path.read_bytes() == b"weights" and path.name == f"{file_hash(src)}.safetensors"
    with pytest.raises(SfbenchError, match="planned 0000"):
        materialise_checkpoint(b"other weights", "0000", tmp_path / "cache")


def test_editing_a_condition_runs_new_episodes_instead_of_reusing_old_ones(tmp_path):
    toml = tmp_path / "c.toml"
    toml.write_text('[conditions.nudge]\nperturbations = [{name = "translation", max_offset = 0.03}]\n')
    s = spec(tmp_path / "runs", conditions=("nudge",), policies=("expert",), episodes=1, seeds=(42,),
             conditions_file=str(toml))
    assert run(s, progress=False)["ran"] == 1
    assert run(s, progress=False)["skipped"] == 1
    toml.write_text('[conditions.nudge]\nperturbations = [{name = "translation", max_offset = 0.06}]\n')
    out = run(s, progress=False)
    assert out["ran"] == 1 and out["skipped"] == 0  # a new definition: the old record does not count
    from robustbench_sf.protocol.conditions import read_current
    frame, chosen = read_current(tmp_path / "runs", toml)
    assert len(frame) == 1 and chosen["dropped"] == 1


def test_a_table_uses_one_checkpoint_per_policy_and_counts_n_honestly(tmp_path):
    import os

    from robustbench_sf.store.results import EpisodeKey, select_current
    store = ResultsStore(tmp_path)
    for ckpt, age, ok in (("old", 1000, True), ("new", 10, False)):
        for pol in ("a2a", "fm_dit"):
            for i in range(10):
                path = store.write(EpisodeKey("close_box", "level0", "d", pol, ckpt, 42, i),
                                   {"success": ok if pol == "a2a" else not ok, "steps": 5})
                os.utime(path, (os.path.getmtime(path) - age,) * 2)
    frame, chosen = select_current(store.read())
    assert chosen["checkpoints"][("close_box", "a2a")] == "new" and chosen["dropped"] == 20
    tab = build_table(frame, "close_box")
    rows = {p: cells for p, _, cells in tab["rows"]}
    assert rows["a2a"][0].n == 10 and rows["a2a"][0].rate == 0.0  # not 20 pooled episodes at 50 %
    (cmp,) = paired_comparison(frame, "close_box", "a2a", "fm_dit")  # unique keys: no crash
    assert cmp["pairs"] == 10 and cmp["only_b"] == 10
    named, _ = select_current(store.read(), checkpoints={"a2a": "old"})
    assert set(named[named["policy"] == "a2a"]["checkpoint"]) == {"old"}


def test_report_page_names_the_blind_verdict_saturation_and_paired_tests(tmp_path):
    from robustbench_sf.analysis.report import write_report
    from robustbench_sf.store.results import EpisodeKey
    store = ResultsStore(tmp_path / "runs")
    for pol, rate in (("a2a", {"level0": 1.0, "level1": 1.0}), ("a2a_blind", {"level0": 0.3, "level1": 0.2}),
                      ("slotflow", {"level0": 1.0, "level1": 0.9})):
        for cond, r in rate.items():
            for i in range(10):
                store.write(EpisodeKey("close_box", cond, "d", pol, "h", 42, i), {"success": i < 10 * r})
    page = write_report(store.read(), "close_box", tmp_path / "close_box.md", "sfbench report ...")
    text = page.read_text()
    assert "a2a_blind (control)" in text and "the task needs the image" in text
    assert "Saturated" in text and "Level 0" in text.split("Saturated")[1].split("\n")[0]
    assert "Level 1" not in text.split("Saturated")[1].split("\n")[0]  # slotflow 90 %: not saturated
    assert "`slotflow` vs `a2a`" in text and "`a2a` vs `a2a_blind`" in text
    assert (tmp_path / "close_box_success.png").stat().st_size > 1000


def test_summary_table_judges_the_instrument_on_the_best_sighted_policy(tmp_path):
    from robustbench_sf.analysis.report import summary_table
    from robustbench_sf.store.results import EpisodeKey
    store = ResultsStore(tmp_path / "runs")
    for pol, rate in (("a2a", 0.6), ("a2a_blind", 0.1), ("slotflow", 1.0), ("expert", 1.0)):
        for i in range(10):
            store.write(EpisodeKey("push_cube", "level0", "d", pol, "h", 42, i), {"success": i < 10 * rate})
    row = summary_table(store.read()).splitlines()[-1]
    assert "| 60 [31-83] n=10 | 10 [2-40] n=10 |" in row
    assert "`slotflow` 100 [72-100] n=10 | yes |" in row  # not the privileged expert, not a2a

"""Progress in a log file is lines, not a garbled redraw."""
import io

from robustbench_sf.util.progress import LogProgress


def test_log_progress_prints_plain_lines_with_count_percent_and_eta():
    out = io.StringIO()
    bar = LogProgress(every_s=0.0, stream=out)
    with bar:
        job = bar.add_task("episodes", total=4, info="")
        for i in range(4):
            bar.update(job, advance=1, info=f"a2a/level0 {i + 1}/4")
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("episodes 1/4 (25%)") and "ETA" in lines[0] and "| a2a/level0 1/4" in lines[0]
    assert lines[-1].startswith("episodes 4/4 (100%)") and "\r" not in out.getvalue()
    assert len(lines) == 4  # no extra line at stop once 100 % was printed


def test_a_resumed_job_starts_at_its_done_part_and_times_only_what_it_advances():
    """A training resumed at step 600 of 1000: lines count from 600, and the rate (hence the ETA)
    comes from the steps this process ran, not from 600 steps done in no time."""
    out = io.StringIO()
    bar = LogProgress(every_s=0.0, stream=out)
    job = bar.add_task("train", total=1000, completed=600, info="")
    bar.tasks[job]["start"] -= 10.0  # as if 10 s went by for the next 10 steps: 1 step/s
    bar.update(job, advance=10)
    line = out.getvalue().splitlines()[0]
    assert line.startswith("train 610/1000 (61%)"), line
    assert " 1.00/s " in line and "ETA 6m30s" in line, line

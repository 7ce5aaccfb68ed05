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

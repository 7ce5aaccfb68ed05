"""The reference store: compaction keeps every record and every table, the manifest (not file
times) says what is current, old-format records are left out with a count, and the shipped store
regenerates the shipped pages byte for byte."""
import filecmp
import json
import os
import re
import shlex
import shutil
import time
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from short_tasks import SOLVABLE_TASK as TASK
from typer.testing import CliRunner

from robustbench_sf.analysis.reference import compact, read_manifest
from robustbench_sf.analysis.render import to_markdown
from robustbench_sf.analysis.tables import build_table
from robustbench_sf.cli import app
from robustbench_sf.protocol.conditions import read_current
from robustbench_sf.run.runner import RunSpec, run
from robustbench_sf.store.results import ResultsStore

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "results" / "reference"


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    """Expert and random policy on pick_cube cut to 100 steps (the expert still lifts the cube) at
    level0 and level2, 2 seeds x 2 episodes."""
    root = tmp_path_factory.mktemp("ref") / "runs"
    spec = RunSpec(TASK, ("level0", "level2"), ("expert", "random"), seeds=(42, 43), episodes=2,
                   profile="test", results=str(root))
    run(spec, workers=1, progress=False, isolate=False)
    return root


def _tables(results):
    frame, _ = read_current(results)
    return to_markdown(build_table(frame, TASK, "main"), ci=True)


def test_compacted_and_per_episode_stores_give_identical_records_and_tables(store, tmp_path):
    manifest = compact(store, tmp_path / "ref")
    assert sorted(p.name for p in (tmp_path / "ref").iterdir()) == ["manifest.json", f"{TASK}.parquet"]
    assert manifest["tasks"][TASK]["episodes"] == 16
    assert set(manifest["tasks"][TASK]["policies"]) == {"expert", "random"}
    a = ResultsStore(store).read().drop(columns="written").sort_values(["condition", "policy", "seed", "episode"])
    b = ResultsStore(tmp_path / "ref").read().drop(columns="written").sort_values(
        ["condition", "policy", "seed", "episode"])
    pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True))
    assert _tables(store) == _tables(tmp_path / "ref")
    assert len(pd.read_parquet(tmp_path / "ref" / f"{TASK}.parquet")) == 16  # plain parquet for any reader


def test_a_variant_table_shows_only_where_one_of_its_variants_has_records_and_pairs_it_with_the_full_method(store):
    from robustbench_sf.analysis.report import variant_layouts, variant_table_lines

    frame, _ = read_current(store)
    assert variant_layouts(frame, TASK) == [] and variant_table_lines(frame, TASK) == []
    as_variant = frame.assign(policy=frame["policy"].map({"expert": "slotflow", "random": "slotflow_no_crop"}))
    assert [kind for kind, _ in variant_layouts(as_variant, TASK)] == ["controlled"]  # no_crop is a Table 4 row
    text = "\n".join(variant_table_lines(as_variant, TASK))
    assert "## Controlled comparison (Table 4)" in text and "`sfbench table --kind controlled`" in text
    assert "`slotflow_no_crop` vs `slotflow` on the same episodes" in text
    level2 = as_variant[as_variant["condition"] == "level2"]
    wins = {p: int(level2[level2["policy"] == p]["success"].sum()) for p in ("slotflow", "slotflow_no_crop")}
    pairs = len(level2) // 2
    a, b = (100 * wins[p] / pairs for p in ("slotflow_no_crop", "slotflow"))
    assert f"| level2 | {pairs} | {a:.0f} % | {b:.0f} % |" in text
    assert "| level0 |" not in text  # the controlled table's columns only: level 1 onwards


def test_the_manifest_not_file_times_says_which_checkpoint_is_current(store, tmp_path):
    ref = tmp_path / "ref"
    compact(store, ref)
    frame = pq.read_table(ref / f"{TASK}.parquet").to_pandas()
    other = frame[frame["policy"] == "random"].copy()
    other["checkpoint"] = "feedfacefeedface"
    other["success"] = True  # a newer, different checkpoint's records
    pq.write_table(pa.Table.from_pandas(other, preserve_index=False), ref / "zz_newer.parquet")
    os.utime(ref / "zz_newer.parquet", (time.time() + 3600, time.time() + 3600))
    before = _tables(store)
    assert _tables(ref) == before  # the manifest names the old checkpoint: the newer file is left out
    from typer.testing import CliRunner

    from robustbench_sf.cli import app
    res = CliRunner().invoke(app, ["store", "compact", "--results", str(ref), "--out", str(tmp_path / "again")])
    assert res.exit_code == 0 and f"{len(other)} records of other checkpoints" in res.output, res.output  # said
    copied = tmp_path / "copied"
    shutil.copytree(ref, copied)  # copying (new file times) changes nothing
    assert _tables(copied) == before


def _copy_with_one_record_edited(store, dest, column, value, name=None):
    """A copy of ``store`` whose first record has ``column`` set to ``value`` (written in place, or
    as a new file ``name`` beside the original)."""
    shutil.copytree(store, dest)
    one = ResultsStore(dest).files()[0]
    table = pq.read_table(one).to_pandas()
    table[column] = value
    pq.write_table(pa.Table.from_pandas(table, preserve_index=False), dest / name if name else one)
    return dest


def test_old_format_records_are_left_out_and_counted(store, tmp_path):
    mixed = _copy_with_one_record_edited(store, tmp_path / "mixed", "format", "sfbench-episode-2")
    frame, chosen = read_current(mixed)
    assert len(frame) == 15 and chosen["old_format"] == 1
    result = CliRunner().invoke(app, ["table", "--task", TASK, "--results", str(mixed)])
    assert result.exit_code == 0
    assert "1 records of an older record format left out" in result.output


def test_store_compact_command_and_report_pages_regenerate_identically(store, tmp_path):
    ref = tmp_path / "ref"
    res = CliRunner().invoke(app, ["store", "compact", "--results", str(store), "--out", str(ref)])
    assert res.exit_code == 0, res.output
    assert read_manifest(ref)["tasks"][TASK]["episodes"] == 16
    pages = []
    for name in ("a", "b"):
        res = CliRunner().invoke(app, ["report", "--results", str(ref), "--out", str(tmp_path / name)])
        assert res.exit_code == 0, res.output
        pages.append(tmp_path / name)
    names = sorted(p.name for p in pages[0].iterdir())
    assert f"{TASK}.md" in names and "summary.md" in names
    match, mismatch, errors = filecmp.cmpfiles(pages[0], pages[1], names, shallow=False)
    assert not mismatch and not errors
    text = (pages[0] / f"{TASK}.md").read_text()
    assert "rollout seeds 42/43" in text and str(tmp_path) not in text.replace(str(ref), "")
    assert "What each condition costs" in text


@pytest.mark.skipif(not (SHIPPED / "manifest.json").exists(), reason="no shipped reference store yet")
def test_the_shipped_reference_store_regenerates_every_shipped_page_byte_for_byte(tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)  # the pages name the store as `results/reference`
    t0 = time.perf_counter()
    res = CliRunner().invoke(app, ["report", "--results", "results/reference", "--out", str(tmp_path)])
    elapsed = time.perf_counter() - t0
    assert res.exit_code == 0, res.output
    tasks = sorted(json.loads((SHIPPED / "manifest.json").read_text())["tasks"])
    for name in [f"{t}.md" for t in tasks] + [f"{t}_success.png" for t in tasks] + ["summary.md"]:
        assert (tmp_path / name).read_bytes() == (ROOT / "docs" / "results" / name).read_bytes(), name
    print(f"regenerated {len(tasks)} task pages in {elapsed:.1f} s")


def _table_lines(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.startswith("|")]


def test_the_readme_headline_is_the_generated_summary_table():
    """The README's headline block holds summary.md's table as generated, not numbers typed in."""
    readme = (ROOT / "README.md").read_text()
    start, end = "<!-- headline:", "<!-- /headline -->"
    assert start in readme and end in readme
    block = readme.split(start, 1)[1].split(end, 1)[0]
    summary = (ROOT / "docs" / "results" / "summary.md").read_text()
    assert _table_lines(block) == _table_lines(summary)


def test_records_of_a_task_not_installed_here_do_not_stop_another_tasks_table(store, tmp_path):
    mixed = _copy_with_one_record_edited(store, tmp_path / "mixed", "task", "someone_elses_task", "foreign.parquet")
    res = CliRunner().invoke(app, ["table", "--task", TASK, "--results", str(mixed)])
    assert res.exit_code == 0, res.output
    assert "| expert (privileged) |" in res.output


def test_recompacting_without_the_checkpoint_files_keeps_what_made_each_row(tmp_path):
    """Adding a row to the shipped store (compact a merged store into it) must not lose the other
    rows' training details because their checkpoint files are not on this machine."""
    import json
    if not (SHIPPED / "manifest.json").is_file():
        pytest.skip("no shipped reference store in this checkout")
    merged, out = tmp_path / "merged", tmp_path / "out"
    shutil.copytree(SHIPPED, merged)
    shutil.copytree(SHIPPED, out)
    compact(merged, out, ["push_cube"])
    before = json.loads((SHIPPED / "manifest.json").read_text())["tasks"]["push_cube"]["policies"]
    after = json.loads((out / "manifest.json").read_text())["tasks"]["push_cube"]["policies"]
    assert after == before


def _table_rows(text: str) -> list[str]:
    return [ln for ln in text.splitlines() if ln.startswith("|")]


def _regenerate_sweep_page(page: Path, tmp_path: Path) -> list[str]:
    """Run the ``sfbench sweep ... --no-run`` command ``page`` names (writing under ``tmp_path``);
    check it ran nothing and gave the page's table and plot; return the page's table rows."""
    command = page.read_text().split("Generated from the stored records by `")[1].split("`")[0]
    args = command.split()[1:]
    out = tmp_path / "sweep"
    args[args.index("--out") + 1] = str(out)
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0 and "0 episodes run" in res.output, res.output
    made = Path(f"{out}.md").read_text()
    assert _table_rows(made) == _table_rows(page.read_text())
    halves = [ln for ln in made.splitlines() if ln.startswith("- ") and "halve" in ln]  # one per policy
    assert halves and halves == [ln for ln in page.read_text().splitlines() if ln.startswith("- ") and "halve" in ln]
    assert Path(f"{out}.png").read_bytes() == page.with_suffix(".png").read_bytes()
    return _table_rows(page.read_text())


SWEEP_PAGES = sorted((ROOT / "docs" / "results").glob("*_sweep.md"))


def test_the_results_ship_sweep_pages():
    assert SWEEP_PAGES, "no *_sweep.md page under docs/results"


@pytest.mark.parametrize("page", SWEEP_PAGES, ids=[p.stem for p in SWEEP_PAGES])
def test_the_shipped_sweep_pages_regenerate_from_the_shipped_sweep_store(page, tmp_path, monkeypatch):
    """Each docs/results/*_sweep.md page names the command that made it; run from a fresh clone
    (no checkpoint, nothing run) it gives the same table and plot, a row per policy it names."""
    monkeypatch.chdir(ROOT)
    command = page.read_text().split("Generated from the stored records by `")[1].split("`")[0]
    policies = command.split().count("--policy")
    assert policies >= 2 and len(_regenerate_sweep_page(page, tmp_path)) == 2 + policies  # header, rule, rows


AXIS_PAGES = sorted((ROOT / "docs" / "results" / "axes_expert").glob("*.md"))


@pytest.mark.parametrize("page", AXIS_PAGES, ids=[p.stem for p in AXIS_PAGES])
def test_the_shipped_expert_dose_ladders_regenerate_from_their_store(page, tmp_path, monkeypatch):
    """Each docs/results/axes_expert page (the expert's success against an axis's dose) names the
    command that made it; run from the checkout (nothing run) it gives the same table and plot."""
    monkeypatch.chdir(ROOT)
    assert len(_regenerate_sweep_page(page, tmp_path)) == 3  # header, rule, the expert


def test_the_shipped_training_budget_page_regenerates_from_its_stores():
    """docs/results/training_budget.md shows the command that made its table; run from the
    checkout, it prints the page's table row for row."""
    import subprocess
    import sys
    page = ROOT / "docs" / "results" / "training_budget.md"
    if not page.is_file():
        pytest.skip("no shipped training-budget page in this checkout")
    text = page.read_text()
    sections = text.split("\n## ")  # one section per (policy, task), each with its command and table
    commands = [sec.split("```bash\n")[1].split("\n```")[0] for sec in sections if "```bash\n" in sec]
    assert commands and all(c.startswith("python benchmarks/training_budget.py ") for c in commands)
    for section, command in zip([sec for sec in sections if "```bash\n" in sec], commands):
        res = subprocess.run([sys.executable, *command.split()[1:]], capture_output=True, text=True, cwd=ROOT)
        assert res.returncode == 0, res.stderr
        rows = _table_rows(res.stdout)
        assert rows == _table_rows(section) and len(rows) >= 5, command  # header, rule, >= 3 budgets


def test_the_floor_causes_demo_coverage_table_regenerates_from_its_stores():
    """docs/results/floor_causes.md's demo-coverage command, run from the checkout, prints its table
    row for row (the paired test of what the demos cover)."""
    import subprocess
    import sys
    page = ROOT / "docs" / "results" / "floor_causes.md"
    if not page.is_file():
        pytest.skip("no shipped floor-causes page in this checkout")
    text = page.read_text()
    blocks = [b.split("\n```")[0] for b in text.split("```bash\n")[1:]]
    commands = [b for b in blocks if b.startswith("python benchmarks/demo_coverage.py ")]
    assert commands
    for command in commands:
        res = subprocess.run([sys.executable, *shlex.split(command)[1:]], capture_output=True, text=True, cwd=ROOT)
        assert res.returncode == 0, res.stderr
        rows = _table_rows(res.stdout)
        assert len(rows) >= 3 and all(row in text for row in rows), command


def test_a_declared_provenance_is_shown_marked_kept_by_recompaction_and_dropped_with_its_checkpoint(store, tmp_path):
    ref = tmp_path / "ref"
    compact(store, ref)
    bad = CliRunner().invoke(app, ["store", "declare", "--out", str(ref), "--task", TASK, "--policy", "mine",
                                   "--commit", "47d8f89", "--evidence", "x"])
    assert bad.exit_code == 2 and "has no row mine" in bad.output and len(bad.output.strip().splitlines()) == 1
    bad = CliRunner().invoke(app, ["store", "declare", "--out", str(ref), "--task", TASK, "--policy", "random",
                                   "--commit", "HEAD", "--evidence", "x"])
    assert bad.exit_code == 2 and "git commit id" in bad.output
    res = CliRunner().invoke(app, ["store", "declare", "--out", str(ref), "--task", TASK, "--policy", "random",
                                   "--commit", "47d8f89", "--cpu", "AMD EPYC", "--threads", "1",
                                   "--evidence", "landed by commit 0000000 from that commit's worktree"])
    assert res.exit_code == 0, res.output

    def page():
        CliRunner().invoke(app, ["report", "--results", str(ref), "--out", str(tmp_path / "pages")])
        return (tmp_path / "pages" / f"{TASK}.md").read_text()
    text = page()
    assert "| AMD EPYC, 1 thread, 47d8f89 (declared, not logged) |" in text
    assert "- random: landed by commit 0000000 from that commit's worktree" in text
    assert "expert" in text and text.count("(declared, not logged)") == 1
    compact(store, ref)  # same checkpoint: the declaration stays
    assert read_manifest(ref)["tasks"][TASK]["policies"]["random"]["declared"]["commit"] == "47d8f89"
    manifest = json.loads((ref / "manifest.json").read_text())  # the row's checkpoint changes: it goes
    manifest["tasks"][TASK]["policies"]["random"]["checkpoint"] = "0123456789abcdef"
    (ref / "manifest.json").write_text(json.dumps(manifest))
    compact(store, ref)
    assert "declared" not in read_manifest(ref)["tasks"][TASK]["policies"]["random"]
    assert "(declared" not in page()


def _tampered(tmp_path, change) -> Path:
    """A copy of the shipped push_cube reference with ``change`` applied to its records."""
    copy = tmp_path / "ref"
    copy.mkdir(parents=True)
    manifest = json.loads((SHIPPED / "manifest.json").read_text())
    manifest["tasks"] = {"push_cube": manifest["tasks"]["push_cube"]}
    (copy / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True))
    frame = pq.read_table(SHIPPED / "push_cube.parquet").to_pandas()
    pq.write_table(pa.Table.from_pandas(change(frame), preserve_index=False), copy / "push_cube.parquet")
    return copy


def test_a_reference_with_one_flipped_success_or_a_dropped_cell_is_refused_naming_the_cell(tmp_path):
    def flip(frame):
        i = frame.index[(frame["policy"] == "a2a") & (frame["condition"] == "level2")][0]
        frame.loc[i, "success"] = not frame.loc[i, "success"]
        return frame

    flipped = _tampered(tmp_path / "a", flip)
    cli = CliRunner()
    assert cli.invoke(app, ["store", "verify", "--results", str(SHIPPED)]).exit_code == 0
    for args in (["store", "verify", "--results", str(flipped)],
                 ["report", "--results", str(flipped), "--out", str(tmp_path / "pages")],
                 ["table", "--task", "push_cube", "--results", str(tmp_path / "none"), "--reference", str(flipped)],
                 ["store", "compact", "--results", str(flipped), "--out", str(tmp_path / "again")]):
        res = cli.invoke(app, args)
        assert res.exit_code == 2 and "push_cube cell level2/a2a does not match its manifest digest" in res.output, \
            (args, res.output)
    assert not (tmp_path / "pages").exists() and not (tmp_path / "again").exists()
    dropped = _tampered(tmp_path / "b", lambda f: f[~((f["policy"] == "vita") & (f["condition"] == "pos"))])
    res = cli.invoke(app, ["store", "verify", "--results", str(dropped)])
    assert res.exit_code == 2 and "cell pos/vita is in the manifest (60 episodes) but not in the records" in res.output


EFFECT_PAGES = sorted(p for p in (ROOT / "docs" / "results").glob("*.md")
                      if "python benchmarks/axis_effects.py " in p.read_text())


@pytest.mark.parametrize("page", EFFECT_PAGES, ids=[p.stem for p in EFFECT_PAGES])
def test_the_shipped_axis_effect_pages_regenerate_from_their_stores(page, tmp_path):
    """Each page of an axis's paired effects names the commands that made its tables and its
    robustness-profile figure; run from the checkout they give the page's tables row for row and
    its figure byte for byte."""
    import subprocess
    import sys
    commands = [c.strip() for c in re.findall(r"```bash\n(.*?)\n```", page.read_text(), flags=re.S)]
    effects = [c for c in commands if c.startswith("python benchmarks/axis_effects.py ")]
    assert len(effects) == 1, page
    res = subprocess.run([sys.executable, *shlex.split(effects[0])[1:]], capture_output=True, text=True, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert _table_rows(res.stdout) == _table_rows(page.read_text()) and len(_table_rows(res.stdout)) > 10
    figures = [c for c in commands if c.startswith("python benchmarks/robustness_profile.py ")]
    shown = re.findall(r"!\[[^\]]*\]\(([^)]+\.png)\)", page.read_text())
    assert len(figures) == len(shown), (page, shown)  # every figure the page shows has its command there
    for command in figures:
        args = shlex.split(command)[1:]
        figure = ROOT / args[args.index("--out") + 1]
        assert figure.name in {Path(name).name for name in shown}, (page, figure)
        args[args.index("--out") + 1] = str(tmp_path / figure.name)
        res = subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=ROOT)
        assert res.returncode == 0, res.stderr
        assert (tmp_path / figure.name).read_bytes() == figure.read_bytes()
        lines = [ln for ln in res.stdout.splitlines() if not ln.startswith("wrote ")]
        assert lines and all(f"- {ln}\n" in page.read_text() for ln in lines)  # the page's half-dose lines


@pytest.mark.parametrize("pair", ["a2a", "a2a,nobody", "a2a,slotflow,expert"])
def test_axis_effects_refuses_a_compare_that_does_not_name_two_of_the_stores_policies(pair):
    """``--compare`` repeats (one paired section per pair); a pair that is not two of the store's
    policies is one line on stderr and exit 2, before any table is printed."""
    import subprocess
    import sys
    res = subprocess.run([sys.executable, "benchmarks/axis_effects.py", "--results", "results/axes/push_cube_delay",
                          "--conditions-file", "results/axes/push_cube_delay_conditions.toml",
                          "--compare", "slotflow,a2a", "--compare", pair], capture_output=True, text=True, cwd=ROOT)
    store = pd.read_parquet(ROOT / "results/axes/push_cube_delay/push_cube.parquet")
    policies = ", ".join(sorted(store["policy"].unique()))
    assert res.returncode == 2 and not res.stdout, res.stdout
    assert res.stderr.strip().splitlines()[-1] == (f"axis_effects.py: error: --compare {pair}: name two of the "
                                                   f"store's policies, A,B ({policies})")

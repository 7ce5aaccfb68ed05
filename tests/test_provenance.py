"""What made a checkpoint: each epoch of its training log names the machine (CPU, threads) and the
source (commit when there is one, always a code hash that a commit can be checked against), and
the reference manifest and its page carry it per row."""
import json
import subprocess
from pathlib import Path

import pytest
from test_training import demo_dir  # noqa: F401  (the module's five synthetic demos)

from robustbench_sf.analysis.reference import _training_info, trained_on
from robustbench_sf.train.training import train_policy
from robustbench_sf.util.provenance import PACKAGE_DIRS, code_hash, code_hash_of_commit, cpu_model, source_identity

ROOT = Path(__file__).resolve().parents[1]


def _git(*args) -> str:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, check=True).stdout


def test_the_code_hash_is_the_checked_out_commits_exactly_when_the_package_files_are_unedited():
    try:
        _git("rev-parse", "HEAD")
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    edited = _git("status", "--porcelain", "--", *PACKAGE_DIRS.values()).strip() != ""
    assert (code_hash_of_commit(ROOT, "HEAD") == code_hash()) is not edited
    ident = source_identity()
    assert ident["commit"] == _git("rev-parse", "HEAD").strip() and ident["clean"] is not edited
    first = _git("rev-list", "--max-parents=0", "HEAD").split()[0]  # another commit: other code
    assert code_hash_of_commit(ROOT, first) != code_hash_of_commit(ROOT, "HEAD")


def test_a_training_log_and_the_manifest_say_which_machine_and_source_made_the_checkpoint(demo_dir, tmp_path):  # noqa: F811
    out = train_policy("fm_dit", "pick_cube", "test", epochs=2, out=tmp_path / "fm.safetensors", data=demo_dir,
                       progress=False)
    rows = [json.loads(x) for x in (tmp_path / "fm.log.jsonl").read_text().splitlines()]
    import torch
    for row in rows:
        assert row["machine"] == {"cpu": cpu_model(), "threads": torch.get_num_threads()}
        assert row["source"] == source_identity() and row["source"]["code_hash"] == code_hash()
    spans = _training_info(out)["trained_on"]
    assert spans == [{"cpu": cpu_model(), "threads": torch.get_num_threads(), **source_identity(), "epochs": [1, 2]}]
    assert trained_on(spans).startswith(f"{cpu_model()}, {torch.get_num_threads()} thread")
    # a training resumed on another machine is two runs of epochs; a log from before this field, none
    (tmp_path / "fm.log.jsonl").write_text("\n".join(
        json.dumps({**r, "machine": {"cpu": "Other CPU", "threads": 1}} if r["epoch"] == 1 else r) for r in rows))
    spans = _training_info(out)["trained_on"]
    assert [(s["cpu"], s["epochs"]) for s in spans] == [(cpu_model(), [1, 1]), ("Other CPU", [2, 2])]
    assert "epochs 2-2: Other CPU, 1 thread, " in trained_on(spans)
    (tmp_path / "fm.log.jsonl").write_text("\n".join(
        json.dumps({k: v for k, v in r.items() if k not in ("machine", "source")}) for r in rows))
    assert _training_info(out)["trained_on"] is None and trained_on(None) == "-"


def test_the_demos_recording_cpu_is_in_the_manifest_and_not_in_the_demo_hash(tmp_path):
    """Pixels rendered on another CPU model differ, so the manifest says where a row's demos were
    recorded; the hash stays a function of what was recorded (``recorded_on`` is not hashed)."""
    from test_data import synthetic_episode

    from robustbench_sf.train.data import dataset_hash, write_dataset

    eps = [synthetic_episode(40, size=32, seed=s) for s in range(3)]
    here = {"cpu": "Some CPU", "renderer": "llvmpipe (LLVM 15.0.6, 256 bits), Mesa 22.3.6"}
    a = write_dataset(tmp_path / "a", eps, {"task": "pick_cube", "image_size": 32, "recorded_on": here})
    b = write_dataset(tmp_path / "b", eps, {"task": "pick_cube", "image_size": 32,
                                            "recorded_on": {"cpu": "Other CPU", "renderer": None}})
    assert dataset_hash(a) == dataset_hash(b)
    out = train_policy("fm_dit", "pick_cube", "test", epochs=1, out=tmp_path / "fm.safetensors", data=a,
                       progress=False)
    from robustbench_sf.train.data import column_digests
    assert _training_info(out)["demos"] == {"hash": dataset_hash(a), "image_size": 32, "count": 3,
                                            "recorded_on": "Some CPU, llvmpipe (LLVM 15.0.6, 256 bits), Mesa 22.3.6",
                                            "digests": column_digests(a)}
    # the page's demos cell names it
    from robustbench_sf.analysis.reference import provenance_lines
    manifest = {"tasks": {"pick_cube": {"policies": {"fm_dit": {"checkpoint": "c", **_training_info(out)}}}}}
    assert "(recorded on Some CPU, llvmpipe (LLVM 15.0.6, 256 bits), Mesa 22.3.6)" in "\n".join(
        provenance_lines(manifest, "pick_cube"))
    meta = json.loads((a / "meta.json").read_text())
    (a / "meta.json").write_text(json.dumps({k: v for k, v in meta.items() if k != "recorded_on"}))
    assert "recorded_on" not in _training_info(out)["demos"]  # demos from before the field: not claimed

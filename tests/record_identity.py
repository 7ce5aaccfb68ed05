"""A fixed small run whose records must not change when the code is reorganised.

``python tests/record_identity.py tests/data/record_identity.json`` adds this machine's records to the
expected values (done before a refactor, once per OpenBLAS kernel family: ``OPENBLAS_CORETYPE=Zen``
adds another on the same machine); ``tests/test_record_identity.py``
re-runs the same keys and compares: every field on a machine the file knows, the key's fields
(``CROSS_CPU``) on any other. A contact-rich expert episode's length and actions move with the last
float bits of the CPU (push_cube ``pos``: 130 steps on an Intel Xeon, 174 on an AMD EPYC), so
records are a function of their key per platform; pairing across platforms rests on the rounded
scene fingerprint.
The expert (privileged, float-driven) and the random policy (its noise stream) on push_cube and
pick_cube, under conditions that exercise every perturbation kind, at the test profile.
"""
from __future__ import annotations

import json
import platform
import sys
from pathlib import Path

RUNS = (  # (task, conditions, policies): every perturbation kind, the expert and a noise stream
    ("push_cube", ("level0", "level3", "pos", "displace_5cm"), ("expert",)),
    ("push_cube", ("level3",), ("random",)),
    ("pick_cube", ("level0",), ("expert",)),
)
FIELDS = ("success", "steps", "definition", "scene_fingerprint", "actions_digest")
CROSS_CPU = ("success", "definition", "scene_fingerprint")  # the same on every platform measured


def machine() -> str:
    """What the exact action digests depend on (the rounded scene fingerprints do not): numpy's
    OpenBLAS kernels, not the CPU's model name (two "AMD EPYC" machines differed; one of them and
    an Intel Xeon agreed)."""
    import mujoco

    from robustbench_sf.util.provenance import blas_core
    return f"{platform.machine()} openblas {blas_core()} mujoco {mujoco.__version__}"


def records(results: Path) -> dict:
    """key -> {field: value} for the fixed run, made in ``results``."""
    from robustbench_sf.run.runner import RunSpec, run
    from robustbench_sf.store.results import ResultsStore

    out = {}
    for task, conditions, policies in RUNS:
        spec = RunSpec(task, conditions, policies, seeds=(42,), episodes=1, profile="test", results=str(results))
        run(spec, workers=1, progress=False, isolate=False)
    for row in ResultsStore(results).read().itertuples():
        key = f"{row.task}/{row.condition}/{row.policy}/{row.seed}/{row.episode}"
        out[key] = {f: (bool(v) if f == "success" else int(v) if f == "steps" else str(v))
                    for f in FIELDS for v in [getattr(row, f)]}
    return out


if __name__ == "__main__":
    import tempfile

    out = Path(sys.argv[1])
    doc = json.loads(out.read_text()) if out.exists() else {"machines": {}}
    with tempfile.TemporaryDirectory() as tmp:
        doc["machines"][machine()] = got = records(Path(tmp) / "runs")
    out.write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    print(f"{len(got)} records of {machine()} -> {out} ({len(doc['machines'])} machines)")

"""Records of a fixed small run equal the ones written before the code was reorganised
(``tests/record_identity.py`` made ``tests/data/record_identity.json``): a refactor that changes
what an episode does, or how it is keyed, fails here."""
import json
from pathlib import Path

from record_identity import machine, records

EXPECTED = json.loads((Path(__file__).parent / "data" / "record_identity.json").read_text())


def test_the_fixed_run_gives_the_records_made_before_the_refactor(tmp_path):
    got = records(tmp_path / "runs")
    want = EXPECTED["records"]
    assert sorted(got) == sorted(want)
    same_machine = machine() == EXPECTED["machine"]  # exact action digests: same CPU and MuJoCo build
    for key, rec in want.items():
        fields = rec if same_machine else {k: v for k, v in rec.items() if k != "actions_digest"}
        assert {k: got[key][k] for k in fields} == fields, key

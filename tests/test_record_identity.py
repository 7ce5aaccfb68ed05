"""Records of a fixed small run equal the ones written before the code was reorganised
(``tests/record_identity.py`` made ``tests/data/record_identity.json``, once per CPU model): a
refactor that changes what an episode does, or how it is keyed, fails here."""
import json
from pathlib import Path

from record_identity import CROSS_CPU, machine, records

EXPECTED = json.loads((Path(__file__).parent / "data" / "record_identity.json").read_text())["machines"]


def test_the_fixed_run_gives_the_records_made_before_the_refactor(tmp_path):
    got = records(tmp_path / "runs")
    known = machine() in EXPECTED  # every field on a known machine; the key's fields on another
    want = EXPECTED[machine()] if known else next(iter(EXPECTED.values()))
    assert sorted(got) == sorted(want)
    for key, rec in want.items():
        fields = rec if known else {k: v for k, v in rec.items() if k in CROSS_CPU}
        assert {k: got[key][k] for k in fields} == fields, key


def test_the_machines_on_file_agree_on_what_is_the_same_across_cpus():
    first, *others = EXPECTED.values()
    for other in others:
        assert sorted(other) == sorted(first)
        for key in first:
            assert {k: other[key][k] for k in CROSS_CPU} == {k: first[key][k] for k in CROSS_CPU}, key

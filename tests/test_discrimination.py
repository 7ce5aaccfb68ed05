"""What each column can rank: the pairs separated and the floor / ceiling / blind-level flags follow
from the records, on synthetic columns whose answer is known."""
import pandas as pd

from robustbench_sf.analysis.discrimination import column, flag_lines


def _records(condition: str, rates: dict, n: int = 60) -> pd.DataFrame:
    """Episodes whose successes are the first ``rate * n`` keys: nested, so a higher rate's successes
    contain a lower one's (all discordant pairs go one way); or, for a set, those key indices."""
    rows = []
    for policy, rate in rates.items():
        for i in range(n):
            rows.append({"task": "push_cube", "condition": condition, "policy": policy, "seed": 42 + i % 3,
                         "episode": i // 3,
                         "success": i in rate if isinstance(rate, set) else bool(i < round(rate * n))})
    return pd.DataFrame(rows)


def test_a_spread_column_ranks_and_a_tied_one_does_not():
    spread = column(_records("c", {"a2a": 0.9, "slotflow": 0.5, "vita": 0.1, "a2a_blind": 0.05}), "c")
    assert spread.pairs == 3 and set(spread.separated) == {("a2a", "slotflow"), ("a2a", "vita"), ("slotflow", "vita")}
    assert spread.ranks and not spread.flags
    tied = column(_records("c", {"a2a": 0.5, "slotflow": 0.5, "vita": 0.48, "a2a_blind": 0.05}), "c")
    assert not tied.ranks and tied.separated == ()


def test_floor_ceiling_and_blind_level_flags():
    floor = column(_records("c", {"a2a": 0.15, "slotflow": 0.1, "vita": 0.05, "a2a_blind": 0.1}), "c")
    assert "floor" in floor.flags
    ceiling = column(_records("c", {"a2a": 1.0, "slotflow": 0.97, "vita": 0.95, "a2a_blind": 0.2}), "c")
    assert ceiling.flags == ("ceiling",)
    # 75 % against a blind 60 % on 60 pairs, discordant 14 / 5: 15 points, not separated after Holm
    blind = set(range(14, 45)) | set(range(45, 50))
    frame = _records("c", {"a2a": 0.75, "slotflow": 0.7, "vita": 0.72, "a2a_blind": blind})
    assert "blind level" in column(frame, "c").flags
    lines = flag_lines(frame, "push_cube", ["c"])
    assert lines[0] == "columns that rank the methods: 0 of 1" and "blind level" in lines[1]

"""The one paired join: two policies' (or two conditions') outcomes on the episode keys both ran.

Every paired statistic in sfbench (McNemar's tests, Tango's interval, the sequential test, the pilot
rates, what each column can rank) starts from ``join_pairs`` and ``pair_counts``.
"""
from __future__ import annotations

import pandas as pd

KEY = ("seed", "episode")
"""A scene key within one task and condition: the two outcomes of a pair share it."""


def outcomes(frame: pd.DataFrame, policy: str, key=KEY) -> pd.Series:
    """``policy``'s successes in ``frame``, as bools indexed by ``key``."""
    return frame[frame["policy"] == policy].set_index(list(key))["success"].astype(bool)


def join_pairs(a: pd.Series, b: pd.Series) -> pd.DataFrame:
    """Columns ``a`` and ``b`` (bool) on the keys both series have (their index), in key order."""
    return pd.concat([a.astype(bool).rename("a"), b.astype(bool).rename("b")], axis=1, join="inner").sort_index()


def pair_counts(joined: pd.DataFrame) -> dict:
    """{"both", "only_a", "only_b", "neither"}: the 2x2 table of a ``join_pairs`` frame."""
    a, b = joined["a"], joined["b"]
    return {"both": int((a & b).sum()), "only_a": int((a & ~b).sum()), "only_b": int((~a & b).sum()),
            "neither": int((~a & ~b).sum())}

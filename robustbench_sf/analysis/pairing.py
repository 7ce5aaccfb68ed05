"""Put a user's records beside the shipped reference records, paired only where the scenes match.

Pairing is verified, never assumed: an episode key (task, condition, seed, episode) of the user's
run is paired with the reference's only when both records carry the same ``scene_fingerprint``
(the initial simulator state and every draw, rounded; ``fingerprint``). Another MuJoCo or
robosuite version, another platform or changed placement code gives other fingerprints; those keys
are left out of every paired test, and one line says how many matched and which package versions
differ.
"""
from __future__ import annotations

import json

import pandas as pd

SCENE = ["task", "condition", "seed", "episode"]


def reference_scenes(ref: pd.DataFrame) -> pd.Series:
    """(task, condition, seed, episode) -> the reference's fingerprint of that scene (every
    reference policy met the same scene; the first non-empty one is taken)."""
    rows = ref.dropna(subset=["scene_fingerprint"])
    return rows.groupby(SCENE)["scene_fingerprint"].first()


def match(user: pd.DataFrame, ref: pd.DataFrame) -> tuple[pd.DataFrame, dict]:
    """The user's records whose scene matches the reference's, and a summary:
    {"keys", "matched", "missing" (keys the reference never ran), "versions": {pkg: (user, ref)}}."""
    scenes = reference_scenes(ref)
    keyed = user.set_index(SCENE)
    ref_fp = scenes.reindex(keyed.index)
    present = ref_fp.notna().to_numpy()
    same = (ref_fp.to_numpy() == keyed["scene_fingerprint"].to_numpy()) & present
    keys = keyed.index[present].unique()
    matched_keys = keyed.index[same].unique()
    summary = {"keys": int(len(keys)), "matched": int(len(matched_keys)),
               "missing": int(len(keyed.index[~present].unique())),
               "versions": version_differences(user, ref)}
    return user[same].reset_index(drop=True), summary


def version_differences(user: pd.DataFrame, ref: pd.DataFrame) -> dict[str, tuple[str, str]]:
    """Packages whose versions differ between the two sets of records: {pkg: (user's, reference's)}."""
    def versions(frame):
        out: dict[str, set] = {}
        for text in frame["versions"].dropna().unique():
            try:
                for k, v in json.loads(text).items():
                    out.setdefault(k, set()).add(str(v))
            except (json.JSONDecodeError, AttributeError):
                continue
        return {k: ", ".join(sorted(v)) for k, v in out.items()}

    mine, theirs = versions(user), versions(ref)
    return {k: (mine.get(k, "-"), theirs.get(k, "-")) for k in sorted(set(mine) | set(theirs))
            if k != "sfbench" and mine.get(k) != theirs.get(k)}


def summary_line(summary: dict) -> str:
    """One line: how many of the run's scene keys match the reference, and why others may not."""
    line = f"scene fingerprints: {summary['matched']} of {summary['keys']} keys match the reference"
    if summary["missing"]:
        line += f" ({summary['missing']} more keys the reference never ran)"
    if summary["matched"] < summary["keys"]:
        diff = summary["versions"]
        line += ("; package versions differ: " + ", ".join(f"{k} {a} here vs {b} in the reference"
                                                         for k, (a, b) in diff.items())
                 if diff else "; same package versions: the scenes themselves differ (task code or platform)")
        line += "; only matched keys are paired"
    return line


def against_reference_markdown(ref: pd.DataFrame, matched: pd.DataFrame, task: str, new: list[str]) -> str:
    """Each new policy against every reference row (blind control included), per condition, on the
    matched scene keys: both rates, discordant pairs, the paired difference new - reference with
    Tango's 95 % score interval, McNemar's exact p."""
    from robustbench_sf.analysis.render import points_interval
    from robustbench_sf.analysis.tables import paired_comparison, row_label

    both = pd.concat([ref[ref["task"] == task], matched[matched["task"] == task]], ignore_index=True)
    lines = ["| new | reference row | condition | pairs | new | ref | new-only | ref-only | new - ref [95 %] | p |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for pol in new:
        for other in sorted(set(ref[ref["task"] == task]["policy"])):
            for r in paired_comparison(both, task, pol, other):
                d = r["diff"]
                lines.append(f"| {pol} | {row_label(other)} | {r['condition']} | {r['pairs']} | {100 * r['a']:.0f} % | "
                             f"{100 * r['b']:.0f} % | {r['only_a']} | {r['only_b']} | "
                             f"{points_interval(d)} | {r['p']:.3g} |")
    return "\n".join(lines)

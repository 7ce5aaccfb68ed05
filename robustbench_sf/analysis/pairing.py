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


def against_reference_rows(ref: pd.DataFrame, matched: pd.DataFrame, task: str, new: list[str]) -> list[dict]:
    """Each new policy against every reference row (blind control included), per condition, on the
    matched scene keys: both rates, discordant pairs, the paired difference new - reference with
    Tango's 95 % score interval, McNemar's exact p, and Holm's p over every comparison returned."""
    from robustbench_sf.analysis.stats import holm
    from robustbench_sf.analysis.tables import paired_comparison, row_label

    both = pd.concat([ref[ref["task"] == task], matched[matched["task"] == task]], ignore_index=True)
    rows = []
    for pol in new:
        for other in sorted(set(ref[ref["task"] == task]["policy"])):
            for r in paired_comparison(both, task, pol, other):
                rows.append({"new": pol, "reference": row_label(other), **r})
    for r, adj in zip(rows, holm([r["p"] for r in rows])):
        r["holm_p"] = adj
    return rows


def against_reference_markdown(rows: list[dict]) -> str:
    from robustbench_sf.analysis.render import points_interval

    lines = ["| new | reference row | condition | pairs | new | ref | new-only | ref-only | new - ref [95 %] | p | "
             "Holm p |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['new']} | {r['reference']} | {r['condition']} | {r['pairs']} | {100 * r['a']:.0f} % | "
                     f"{100 * r['b']:.0f} % | {r['only_a']} | {r['only_b']} | {points_interval(r['diff'])} | "
                     f"{r['p']:.3g} | {r['holm_p']:.3g} |")
    return "\n".join(lines)


def against_reference_latex(rows: list[dict]) -> str:
    from robustbench_sf.analysis.render import points_interval

    out = ["\\begin{tabular}{lllrrrrrlrr}", "\\toprule",
           "New & Reference & Condition & Pairs & New & Ref & New only & Ref only & New $-$ ref [95\\%] & $p$ & "
           "Holm $p$ \\\\", "\\midrule"]
    for r in rows:
        esc = [str(x).replace("_", "\\_") for x in (r["new"], r["reference"], r["condition"])]
        out.append(f"{esc[0]} & {esc[1]} & {esc[2]} & {r['pairs']} & {100 * r['a']:.0f} & {100 * r['b']:.0f} & "
                   f"{r['only_a']} & {r['only_b']} & {points_interval(r['diff'])} & {r['p']:.3g} & "
                   f"{r['holm_p']:.3g} \\\\")
    return "\n".join(out + ["\\bottomrule", "\\end{tabular}"])


def against_reference_csv(rows: list[dict]) -> str:
    lines = ["new,reference,condition,pairs,new_rate,ref_rate,new_only,ref_only,diff,diff_lo,diff_hi,p,holm_p"]
    for r in rows:
        d = r["diff"]
        lines.append(f"{r['new']},{r['reference']},{r['condition']},{r['pairs']},{r['a']:.4f},{r['b']:.4f},"
                     f"{r['only_a']},{r['only_b']},{d['diff']:.4f},{d['lo']:.4f},{d['hi']:.4f},{r['p']:.4g},"
                     f"{r['holm_p']:.4g}")
    return "\n".join(lines)

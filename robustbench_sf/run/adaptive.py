"""Runs that stop when the answer is known (``sfbench run --until-decided A:B / --until-halfwidth W``).

Each condition is run in rounds: every round adds the next block of ``batch`` episode indices for
every seed (a fixed key order: block 0 of seeds 42, 43, 44, then block 1, ...), then the rule of
``sequential`` looks at every stored paired episode of the cell. The cell stops when the rule has
decided (or, for --until-decided, found a decision out of reach by the cap), or at the cap
(``--episodes`` per seed). The runner resumes as always (stored episodes are skipped): a re-run
with the same design replays the same looks and stops where the first did. --until-decided's
design is its cap and its rounds (the test spends its error over them); a re-run of a cell under
another cap or round size is another test on the same records and is refused. What stopped each
cell is written beside the records, ``<results>/.sequential/<task>/<condition>/<rule>.json``, and
``sfbench table`` prints it under the table.
"""
from __future__ import annotations

import dataclasses
import json

from robustbench_sf.analysis.sequential import discordant_outcomes, rate_confidence_sequence, sequential_test
from robustbench_sf.errors import SfbenchError
from robustbench_sf.util.atomic import atomic_write_text


def parse_pair(text: str) -> tuple[str, str]:
    parts = [p.strip() for p in text.split(":")]
    if len(parts) != 2 or not all(parts) or parts[0] == parts[1]:
        raise SfbenchError(f"--until-decided takes two different policies as A:B, got {text!r}")
    return parts[0], parts[1]


def _cell(results: str, task: str, condition: str, policies, max_episode: int):
    from robustbench_sf.protocol.conditions import read_current

    frame, _ = read_current(results, task=task, condition=condition, policy=list(policies))
    return frame[frame["episode"] < max_episode]


def _recorded_faults(frame, condition: str) -> dict[str, int]:
    """"policy/condition: reason" -> episodes, of the cell's records that are faults."""
    if frame is None or frame.empty or "failure" not in frame:
        return {}
    bad = frame[frame["failure"].fillna("").astype(str) != ""]
    return {f"{p}/{condition}: {reason}": int(len(g)) for (p, reason), g in bad.groupby(["policy", "failure"])}


def paired_state(frame, a: str, b: str, alpha: float, looks: list[int], cap_pairs: int,
                 comparisons: int = 1) -> dict:
    """The group sequential test of ``a`` against ``b`` on the keys both ran, in key order (episode,
    then seed: every round of the run adds a prefix of it), replayed over the rounds that ended at
    ``looks`` episodes per seed, with ``cap_pairs`` planned pairs, held to alpha / ``comparisons``."""
    from robustbench_sf.analysis.paired import join_pairs, outcomes

    key = ("episode", "seed")
    both = join_pairs(outcomes(frame, a, key), outcomes(frame, b, key)).reset_index()  # in key order
    x = discordant_outcomes(both["a"], both["b"])
    episode = both["episode"].to_numpy()
    test = sequential_test(x, [int((episode < n).sum()) for n in looks], cap_pairs, alpha, comparisons)
    return {"pairs": int(len(both)), "only_a": int((x > 0).sum()), "only_b": int((x < 0).sum()),
            "comparisons": comparisons, "decided": test["decided"], "futile": test["futile"],
            "bound": test["bound"], "spent": test["spent"], "cap_pairs": cap_pairs}


def rate_state(frame, policy: str, alpha: float) -> dict:
    s = frame[frame["policy"] == policy]["success"].astype(bool)
    lo, hi = rate_confidence_sequence(int(s.sum()), len(s), alpha)
    return {"episodes": int(len(s)), "successes": int(s.sum()), "lo": lo, "hi": hi, "halfwidth": (hi - lo) / 2}


def run_adaptive(spec, run_fn, pair: tuple[str, str] | None = None, halfwidth: float | None = None,
                 alpha: float = 0.05, record_names: dict[str, str] | None = None, **run_kw) -> list[dict]:
    """Run ``spec`` condition by condition in rounds of ``spec.batch`` episodes per seed until the
    rule decides or ``spec.episodes`` per seed is reached. ``pair``: the group sequential paired test
    of A against B (both must be in ``spec.policies``); ``halfwidth``: every policy's confidence sequence half-width
    at most this. ``record_names``: a --policy name -> the name its records take, where they differ
    (a ``pkg.mod:Class``). Returns one dict per condition (and policy, for ``halfwidth``) saying why it stopped."""
    if (pair is None) == (halfwidth is None):
        raise SfbenchError("give one of --until-decided A:B or --until-halfwidth W")
    names = [(record_names or {}).get(p, p) for p in spec.policies]  # what the records are keyed by
    if pair and not set(pair) <= set(names):
        raise SfbenchError(f"--until-decided {pair[0]}:{pair[1]} needs both policies in --policy (by the names "
                           f"their records take: {', '.join(names)})")
    if halfwidth is not None and not 0 < halfwidth < 0.5:
        raise SfbenchError(f"--until-halfwidth must be in (0, 0.5), got {halfwidth}")
    if not 0 < alpha < 1:
        raise SfbenchError(f"--alpha must be in (0, 1), got {alpha}")
    step = max(1, spec.batch)
    design = {"cap_per_seed": spec.episodes, "round": step, "seeds": list(spec.seeds)}
    if pair:
        _check_design(spec, pair, design)
    outcomes = []
    for cond in spec.conditions:
        n, state, looks = 0, None, []
        while n < spec.episodes:
            n = min(spec.episodes, n + step)
            looks.append(n)
            run_fn(dataclasses.replace(spec, conditions=(cond,), episodes=n), **run_kw)
            frame = _cell(spec.results, spec.task, cond, names, n)
            if pair:
                state = paired_state(frame, *pair, alpha, looks, spec.episodes * len(spec.seeds),
                                     comparisons=len(spec.conditions))
                if state["decided"] or state["futile"]:
                    break
            else:
                state = {p: rate_state(frame, p, alpha) for p in names}
                if all(s["halfwidth"] <= halfwidth for s in state.values()):
                    break
        faults = _recorded_faults(frame, cond)  # this run's and any recorded before on these keys
        decided = (state["decided"] is not None) if pair else all(s["halfwidth"] <= halfwidth for s in state.values())
        stopped = "decided" if decided else "futile" if pair and state["futile"] else "cap"
        out = {"task": spec.task, "condition": cond, "rule": f"decided:{pair[0]}:{pair[1]}" if pair
               else f"halfwidth:{halfwidth}", "alpha": alpha, "episodes_per_seed": n, "cap_per_seed": spec.episodes,
               "seeds": list(spec.seeds), "stopped": stopped, "state": state, "faults": faults}
        if pair:
            out["design"] = {"test": TEST, **design}
        _write_marker(spec.store, out)
        outcomes.append(out)
    return outcomes


TEST = "group-sequential-1"
"""The --until-decided test a marker was made by (``sequential.sequential_test``)."""


def _check_design(spec, pair: tuple[str, str], design: dict) -> None:
    """A cell already tested under another cap, round size or seeds is refused: the test spent its
    error over that design, and looking again under another is a second test on the same records."""
    rule = f"decided:{pair[0]}:{pair[1]}"
    for marker in markers(spec.store, spec.task):
        old = marker.get("design")
        if marker["rule"] != rule or marker["condition"] not in spec.conditions or not isinstance(old, dict) \
                or old.get("test") != TEST:
            continue
        if {k: old.get(k) for k in design} != design:
            raise SfbenchError(
                f"--until-decided {pair[0]}:{pair[1]} on {marker['condition']} was tested with --episodes "
                f"{old.get('cap_per_seed')}, --batch {old.get('round')} and seeds {old.get('seeds')}; another design "
                f"on the same records is another test (its error is not controlled): keep that design, or run it "
                f"into another --results store")


def _write_marker(store, out: dict) -> None:
    path = store.sequential_marker(out["task"], out["condition"], out["rule"])
    atomic_write_text(path, json.dumps(out, indent=1, sort_keys=True, default=float) + "\n")


def markers(results, task: str) -> list[dict]:
    """What stopped each adaptive cell of ``task`` in the store (a ``ResultsStore`` or its path;
    empty when none was adaptive)."""
    from robustbench_sf.store.results import ResultsStore

    store = results if isinstance(results, ResultsStore) else ResultsStore(results)
    out = []
    for path in store.sequential_markers(task):
        try:
            marker = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError, OSError, RecursionError):
            continue
        if _well_formed(marker):  # a marker is data: one that is not what run_adaptive writes is skipped
            out.append(marker)
    return out


def _well_formed(m) -> bool:
    """Whether ``m`` has the shape ``run_adaptive`` writes (so ``describe`` cannot fail on it)."""
    if not isinstance(m, dict) or not isinstance(m.get("rule"), str) or not isinstance(m.get("state"), dict):
        return False
    ints = ("episodes_per_seed", "cap_per_seed")
    if not all(isinstance(m.get(k), int) and not isinstance(m.get(k), bool) and m[k] >= 0 for k in ints):
        return False
    alpha = m.get("alpha")
    if not isinstance(alpha, (int, float)) or isinstance(alpha, bool) or not 0 < alpha < 1:
        return False
    if not isinstance(m.get("seeds"), list) or not isinstance(m.get("condition"), str) or \
            m.get("stopped") not in ("decided", "cap", "futile"):
        return False
    parts = m["rule"].split(":")
    if parts[0] == "decided":
        s = m["state"]
        numbers = ("only_a", "only_b", "pairs") + (("e_value",) if "e_value" in s else ("spent", "cap_pairs"))
        return len(parts) == 3 and all(isinstance(s.get(k), (int, float)) and not isinstance(s.get(k), bool)
                                       for k in numbers) and s.get("decided") in ("a", "b", None)
    if parts[0] == "halfwidth":
        return len(parts) == 2 and all(isinstance(v, dict) and all(isinstance(v.get(k), (int, float))
                                                                  for k in ("lo", "hi")) for v in m["state"].values())
    return False


def describe(marker: dict) -> str:
    """One line: the cell, the rule, where it stopped and why."""
    n, cap, seeds = marker["episodes_per_seed"], marker["cap_per_seed"], len(marker["seeds"])
    head = (f"{marker['condition']}: {marker['rule']} (alpha {marker['alpha']}) stopped at {n * seeds} episodes "
            "per policy")
    if marker["rule"].startswith("decided:"):
        _, a, b = marker["rule"].split(":")
        s = marker["state"]
        counts = f"discordant {s['only_a']}/{s['only_b']} of {s['pairs']} pairs"
        if "e_value" in s:  # a marker of the betting e-process, the rule before group-sequential-1
            test = f"e-process {s['e_value']:.2f}"
        else:
            test = f"|A only - B only| bound {s.get('bound') if s.get('bound') is not None else '-'}, error spent " \
                   f"{s['spent']:.3g}"
        why = {"decided": f"{a if s['decided'] == 'a' else b} is better ({counts}; {test})",
               "futile": f"undecided, a decision out of reach by the cap ({counts})",
               "cap": f"undecided at the cap ({counts}; {test})"}[marker["stopped"]]
    else:
        why = ("every policy's interval is narrow enough: " if marker["stopped"] == "decided" else "at the cap: ") + \
            ", ".join(f"{p} [{100 * s['lo']:.0f}-{100 * s['hi']:.0f}]" for p, s in marker["state"].items())
    early = f" of {cap * seeds} planned, early" if n < cap else " (the cap)"
    return head + early + ": " + why

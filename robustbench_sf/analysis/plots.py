"""Pictures from records: success per condition per policy (grouped bars with Wilson intervals)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from robustbench_sf.analysis.stats import wilson


def success_ci(frame: pd.DataFrame, policy: str, condition: str) -> tuple[float, float, float]:
    """(success rate, Wilson 95 % low, high) of ``policy`` under ``condition``; NaNs without records."""
    g = frame[(frame["policy"] == policy) & (frame["condition"] == condition)]["success"]
    if not len(g):
        return np.nan, np.nan, np.nan
    lo, hi = wilson(int(g.sum()), len(g))
    return float(g.mean()), lo, hi


def _n_label(frame: pd.DataFrame) -> str:
    """'n=60' (episodes per condition), or 'n=20-60' when the cells differ."""
    counts = frame.groupby("condition").size()
    lo, hi = int(counts.min()), int(counts.max())
    return f"n={lo}" if lo == hi else f"n={lo}-{hi}"


def plot_success(frame: pd.DataFrame, task: str, png: str | Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frame = frame[frame["task"] == task]
    from robustbench_sf.protocol.conditions import builtin_conditions

    order = list(builtin_conditions())
    present = set(frame["condition"])
    conditions = [c for c in order if c in present] + sorted(present - set(order))
    from robustbench_sf.analysis.tables import is_ablation
    policies = sorted(frame["policy"].unique())
    policies = [p for p in policies if not is_ablation(p)] or policies  # variants: the ablation tables
    fig, ax = plt.subplots(figsize=(max(6, 1.2 * len(conditions) * max(1, len(policies)) / 3), 4))
    width = 0.8 / max(1, len(policies))
    x = np.arange(len(conditions))
    from robustbench_sf.analysis.tables import row_label
    for i, pol in enumerate(policies):
        rates, los, his = [], [], []
        for c in conditions:
            rate, lo, hi = success_ci(frame, pol, c)
            rates.append(rate)
            los.append(rate - lo)
            his.append(hi - rate)
        ax.bar(x + i * width - 0.4 + width / 2, np.array(rates) * 100, width,
               yerr=np.clip(np.array([los, his]), 0, None) * 100, capsize=2,
               label=f"{row_label(pol)} ({_n_label(frame[frame['policy'] == pol])})")
    ax.set_xticks(x)
    ax.set_xticklabels(conditions, rotation=20)
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 105)
    ax.set_title(f"{task}: success per condition (Wilson 95% intervals)")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))  # outside: never over a bar
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)
    return Path(png)


def mid_rollout_doses(conditions, conditions_file: str | None = None) -> tuple[dict[str, float], str]:
    """Condition -> dose for the conditions that apply one mid-rollout perturbation (class attribute
    ``acts_mid_rollout``) and nothing else, all of one kind, read from its ``dose`` parameter; the
    protocol's default condition is dose 0. Returns ({condition: dose}, "perturbation.param")."""
    from robustbench_sf.protocol.conditions import all_conditions
    from robustbench_sf.protocol.definition import default_condition
    from robustbench_sf.registry import PERTURBATIONS

    table, found = all_conditions(conditions_file), {}
    for c in conditions:
        cond = table.get(c)
        if cond is None or len(cond.perturbations) != 1:
            continue
        (name, params), = cond.perturbations
        cls = PERTURBATIONS.get(name)
        if getattr(cls, "acts_mid_rollout", False) and cls.dose:
            found[c] = (f"{name}.{cls.dose}", float(params.get(cls.dose, getattr(cls, cls.dose))))
    if not found:
        return {}, ""
    what = sorted({kind for kind, _ in found.values()})[0]  # several kinds: the first alone
    doses = {c: dose for c, (kind, dose) in found.items() if kind == what}
    doses[default_condition()] = 0.0
    return doses, what


def plot_recovery(frame: pd.DataFrame, task: str, png: str | Path) -> Path:
    """Success (%) against the dose of the mid-rollout perturbation (``mid_rollout_doses``; the
    paper's: displacement distance, shown in cm), one line per policy, with Wilson intervals; 0 is
    the protocol's default condition."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from robustbench_sf.errors import SfbenchError

    frame = frame[frame["task"] == task]
    dist, what = mid_rollout_doses(frame["condition"].unique())
    if not dist:
        raise SfbenchError(f"no records of a mid-rollout perturbation for task '{task}'")
    metres = what.endswith(("distance", "offset"))
    dist = {c: 100 * d if metres else d for c, d in dist.items()}
    fig, ax = plt.subplots(figsize=(6, 4))
    from robustbench_sf.analysis.tables import is_ablation, row_label
    for pol in [p for p in sorted(frame["policy"].unique()) if not is_ablation(p)]:
        pts = []
        for c, d in sorted(dist.items(), key=lambda kv: kv[1]):
            rate, lo, hi = success_ci(frame, pol, c)
            if not np.isnan(rate):
                pts.append((d, 100 * rate, 100 * lo, 100 * hi))
        if pts:
            d, r, lo, hi = map(np.array, zip(*pts))
            sub = frame[(frame["policy"] == pol) & frame["condition"].isin(list(dist))]
            ax.plot(d, r, marker="o", label=f"{row_label(pol)} ({_n_label(sub)})")
            ax.fill_between(d, lo, hi, alpha=0.12)
    ax.set_xlabel(f"{what} ({'cm' if metres else 'dose'})")
    ax.set_ylabel("success (%)")
    ax.set_ylim(0, 105)
    ax.set_title(f"{task}: recovery after mid-rollout displacement")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))  # outside: never over a line
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    plt.close(fig)
    return Path(png)

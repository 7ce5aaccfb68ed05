"""SlotFlow vs A2A under the position shift, 150 paired episodes per bar: which ingredients matter.

Records come from these runs (close_box, quick profile, `pos`, seeds 42,43,44 x 50 episodes):

    # demos with the task's +-2 cm placement jitter (the default checkpoints)
    sfbench run --policy a2a -c pos --seeds 42,43,44 --episodes 50 --results results/runs_pos150
    sfbench run --policy slotflow -c pos --seeds 42,43,44 --episodes 50 --results results/runs_pos150
    # demos with +-8 cm jitter: sfbench demos --task close_box --n 50 --image-size 84 --train-jitter 0.08 \
    #   --out data/demos/close_box_quick_jitter8;
    #   sfbench train ... --data that --out checkpoints/close_box_jitter8/P_quick.safetensors
    sfbench run --policy P --checkpoint checkpoints/close_box_jitter8/P_quick.safetensors ... \
        --results results/runs_jitter8_pos150
    # SlotFlow with --set anchor_gain=100, on either demo set: results/runs_gain100_{std,jitter8}_pos150

    python benchmarks/pos_shift_study.py   # prints the table, McNemar vs A2A, writes the PNG
"""
from __future__ import annotations

import pandas as pd

import robustbench_sf  # noqa: F401
from robustbench_sf.analysis.stats import mcnemar_exact, wilson
from robustbench_sf.store.results import ResultsStore

BARS = [("+-2 cm demos", "a2a", "results/runs_pos150", "a2a"),
        ("+-2 cm demos", "slotflow", "results/runs_pos150", "slotflow"),
        ("+-2 cm demos", "slotflow, anchor gain 100", "results/runs_gain100_std_pos150", "slotflow"),
        ("+-8 cm demos", "a2a", "results/runs_jitter8_pos150", "a2a"),
        ("+-8 cm demos", "slotflow", "results/runs_jitter8_pos150", "slotflow"),
        ("+-8 cm demos", "slotflow, anchor gain 100", "results/runs_gain100_jitter8_pos150", "slotflow")]


def main(png: str = "results/close_box_quick_pos_study.png") -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    key = ["seed", "episode"]
    series = {}
    for demos, label, store, policy in BARS:
        f = ResultsStore(store).read(task="close_box", policy=[policy])
        series[(demos, label)] = f[f["condition"] == "pos"].set_index(key)["success"]
    fig, ax = plt.subplots(figsize=(7, 4))
    print("| demos | policy | pos success | 95% CI | n | vs a2a (same demos): discordant, McNemar p |")
    print("|---|---|---|---|---|---|")
    for i, ((demos, label), s) in enumerate(series.items()):
        lo, hi = wilson(int(s.sum()), len(s))
        base = series[(demos, "a2a")]
        j = pd.concat([s.rename("a"), base.rename("b")], axis=1, join="inner")
        oa, ob = int((j.a & ~j.b).sum()), int((~j.a & j.b).sum())
        vs = "-" if label == "a2a" else f"{oa}/{ob}, p = {mcnemar_exact(oa, ob):.2g}"
        print(f"| {demos} | {label} | {100 * s.mean():.0f}% | {100 * lo:.0f}-{100 * hi:.0f} | {len(s)} | {vs} |")
        ax.bar(i + (i >= 3) * 0.6, 100 * s.mean(), yerr=[[100 * (s.mean() - lo)], [100 * (hi - s.mean())]],
               capsize=3, color=["tab:blue", "tab:purple", "tab:pink"][i % 3], label=label if i < 3 else None)
    ax.set_xticks([1, 4.6])
    ax.set_xticklabels(["demos +-2 cm (task default)", "demos +-8 cm"])
    ax.set_ylabel("success under pos shift (%)")
    ax.set_ylim(0, 100)
    ax.set_title("close_box, quick profile: 150 paired pos episodes per bar")
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(png, dpi=100)
    print(f"wrote {png}")


if __name__ == "__main__":
    main()

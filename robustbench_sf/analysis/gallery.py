"""The failure gallery: a run's recorded failures (``sfbench run --record N``) in one place.

Videos live under ``<results>/../videos/<task>/<condition>/<policy>_seed<s>_ep<i>_<outcome>.<mp4|gif>``.
``build_gallery`` writes ``gallery.html`` (every failure video, playable, grouped by condition and
policy, with the record's failure reason) and ``gallery.png`` (a contact sheet: each failure's last
frame, one row per condition), both next to the videos."""
from __future__ import annotations

import html
import re
from pathlib import Path

import numpy as np

from robustbench_sf.errors import SfbenchError

VIDEO_NAME = re.compile(r"^(?P<policy>.+)_seed(?P<seed>\d+)_ep(?P<episode>\d+)_"
                        r"(?P<outcome>success|failure)\.(mp4|gif)$")


def failure_videos(videos: Path, task: str) -> dict[str, list[dict]]:
    """condition -> [{path, policy, seed, episode}] of the recorded failures, sorted."""
    out: dict[str, list[dict]] = {}
    for path in sorted((videos / task).glob("*/*")):
        m = VIDEO_NAME.match(path.name)
        if m and m["outcome"] == "failure":
            out.setdefault(path.parent.name, []).append({"path": path, "policy": m["policy"],
                                                         "seed": int(m["seed"]), "episode": int(m["episode"])})
    return out


def last_frame(path: Path) -> np.ndarray:
    import imageio.v3 as iio
    frames = iio.imread(path, index=None)
    return np.asarray(frames[-1])


def build_gallery(results: str | Path, task: str, per_row: int = 8) -> tuple[Path, Path]:
    """Write the gallery page and contact sheet for ``task``; returns (html, png)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from robustbench_sf.store.results import ResultsStore

    results = Path(results)
    videos = results.parent / "videos"
    found = failure_videos(videos, task)
    if not found:
        raise SfbenchError(f"no recorded failures for {task} under {videos / task} (record some with "
                           f"`sfbench run --task {task} --record N`)")
    reasons = {}
    if results.exists():
        frame = ResultsStore(results).read(task=task)
        reasons = {(r.condition, r.policy, r.seed, r.episode): r.failure for r in frame.itertuples()}
    out_dir = videos / task
    parts = [f"<html><head><meta charset='utf-8'><title>{task}: failures</title></head><body>",
             f"<h1>{html.escape(task)}: recorded failures</h1>"]
    for cond, items in found.items():
        parts.append(f"<h2>{html.escape(cond)} ({len(items)})</h2><div style='display:flex;flex-wrap:wrap'>")
        for it in items:
            rel = it["path"].relative_to(out_dir).as_posix()
            why = reasons.get((cond, it["policy"], it["seed"], it["episode"])) or "did not succeed within the horizon"
            tag = (f"<video src='{rel}' controls loop width='168'></video>" if rel.endswith(".mp4")
                   else f"<img src='{rel}' width='168'>")
            parts.append(f"<figure style='margin:4px'>{tag}<figcaption>{html.escape(it['policy'])} seed "
                         f"{it['seed']} ep {it['episode']}<br><small>{html.escape(why)}</small></figcaption></figure>")
        parts.append("</div>")
    parts.append("</body></html>")
    page = out_dir / "gallery.html"
    page.write_text("\n".join(parts) + "\n")
    rows = len(found)
    cols = min(per_row, max(len(v) for v in found.values()))
    fig, axes = plt.subplots(rows, cols, figsize=(1.8 * cols, 2.0 * rows), squeeze=False)
    for r, (cond, items) in enumerate(found.items()):
        for c in range(cols):
            ax = axes[r][c]
            ax.axis("off")
            if c < len(items):
                it = items[c]
                ax.imshow(last_frame(it["path"]))
                ax.set_title(f"{it['policy']} s{it['seed']} e{it['episode']}", fontsize=7)
        axes[r][0].text(-0.08, 0.5, cond, transform=axes[r][0].transAxes, rotation=90, ha="right", va="center",
                        fontsize=8)
    fig.suptitle(f"{task}: last frame of each recorded failure", fontsize=9)
    fig.tight_layout()
    sheet = out_dir / "gallery.png"
    fig.savefig(sheet, dpi=100)
    plt.close(fig)
    return page, sheet

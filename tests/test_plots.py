"""Pictures: legends carry n; the CFM overlay marks stay visible on red, blue and yellow objects."""
from types import SimpleNamespace

import numpy as np
import pandas as pd
import torch

from robustbench_sf.analysis.plots import _n_label, plot_success


def test_success_plot_legend_names_the_episode_counts(tmp_path, monkeypatch):
    frame = pd.DataFrame([{"task": "pick_cube", "policy": p, "condition": c, "seed": 42, "episode": i,
                           "success": i % 2 == 0}
                          for p, c, n in (("a2a", "level0", 4), ("a2a", "pos", 2), ("a2a_blind", "level0", 4))
                          for i in range(n)])
    assert _n_label(frame[frame["policy"] == "a2a"]) == "n=2-4"
    assert _n_label(frame[frame["policy"] == "a2a_blind"]) == "n=4"
    import matplotlib.axes
    labels = []
    real = matplotlib.axes.Axes.bar
    def bar(self, *a, **k):
        labels.append(k["label"])
        return real(self, *a, **k)
    monkeypatch.setattr(matplotlib.axes.Axes, "bar", bar)
    assert plot_success(frame, "pick_cube", tmp_path / "s.png").stat().st_size > 1000
    assert labels == ["a2a (n=2-4)", "a2a_blind (control) (n=4)"]


def test_cfm_overlay_marks_show_on_any_object_colour():
    from robustbench_sf.policies.slotflow.evaluate import MASK_RGB, overlay
    mask = np.zeros((32, 32), bool)
    mask[10:20, 10:20] = True
    out = SimpleNamespace(mask_prob=torch.tensor(mask, dtype=torch.float32)[None],
                          box=torch.tensor([[8., 8., 14., 14.]]),
                          centroid=torch.tensor([[15 / 32, 15 / 32]]))
    for colour in ((220, 30, 25), (25, 75, 215), (240, 190, 25)):  # the tasks' red, blue, yellow objects
        image = np.zeros((32, 32, 3), np.uint8)
        image[mask] = colour
        tile = np.asarray(overlay(image, out, 0, mask)).astype(int)
        tinted = tile[tile.shape[0] * 13 // 32, tile.shape[1] * 12 // 32]  # inside the mask, off the marks
        assert np.abs(tinted - (np.array(colour) + MASK_RGB) / 2).max() <= 1
        assert np.abs(tinted - np.array(colour)).max() > 60  # the tint is visible on this object
        assert ((tile == 255).all(axis=2)).sum() > 50  # white outline and cross

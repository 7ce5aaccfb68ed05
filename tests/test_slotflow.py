"""SlotFlow: the CFM's parts do what they claim, the variants differ only where their names say,
and the two training stages run, resume and reuse the CFM."""
import dataclasses
import json

import numpy as np
import pytest
import torch

from robustbench_sf.errors import SfbenchError
from robustbench_sf.policies.slotflow.anchor import SpatialAnchor
from robustbench_sf.policies.slotflow.backbones import make_backbone
from robustbench_sf.policies.slotflow.cascade import crop_resize, crop_to_global, mask_boxes, mask_centroid
from robustbench_sf.policies.slotflow.cfm import CFM, CFMConfig
from robustbench_sf.policies.slotflow.distill import distill_cfm, load_cfm
from robustbench_sf.policies.slotflow.policy import VARIANTS
from robustbench_sf.registry import POLICIES
from robustbench_sf.train.training import Recipe

TINY_CFM = dict(width=32, slot_dim=32, decoder_hidden=16)
TINY_POLICY = {"feat_dim": 16, "cond_dim": 64, "latent_dim": 64, "slot_dim": 32, "cfm_width": 32,
               "decoder_hidden": 16}


def synthetic(n: int, size: int = 32, seed: int = 0):
    """Noisy two-tone backgrounds with one red square (side 8-12 px) each: images, masks."""
    r = np.random.default_rng(seed)
    images = np.empty((n, size, size, 3), np.uint8)
    masks = np.zeros((n, size, size), bool)
    for i in range(n):
        base = r.integers(40, 200, 3)
        images[i] = np.clip(base + r.normal(0, 25, (size, size, 3)), 0, 255)
        side = r.integers(8, 13)
        y, x = r.integers(0, size - side, 2)
        images[i, y:y + side, x:x + side] = (230, 30, 30)
        masks[i, y:y + side, x:x + side] = True
    return images, masks


def test_slot_attention_gives_the_foreground_slot_the_masked_object(tmp_path):
    images, masks = synthetic(96)
    path = distill_cfm(CFMConfig(**TINY_CFM), images, masks, tmp_path / "cfm.safetensors", epochs=40,
                       recipe=Recipe(warmup_steps=10, batch_size=32, lr=2e-3), progress=False)
    cfm = load_cfm(path)
    test_images, test_masks = synthetic(16, seed=1)
    x = torch.as_tensor(test_images)
    from robustbench_sf.policies.nn.encoders import image_to_tensor
    tok = cfm.backbone(image_to_tensor(x))
    with torch.no_grad():
        _, attn = cfm.coarse(tok)
    m = torch.nn.functional.adaptive_avg_pool2d(torch.as_tensor(test_masks).float()[:, None], tok.shape[2:])
    m = m.flatten(1)
    fg = cfm.coarse.fg_index()
    share_fg = (attn[:, fg] * m).sum(1) / m.sum(1)  # how much of the object the foreground slot holds
    share_bg = (attn[:, 1 - fg] * m).sum(1) / m.sum(1)
    assert float(share_fg.mean()) > 0.6 and bool((share_fg > share_bg).float().mean() >= 0.8), (share_fg, share_bg)
    out = cfm.encode(x)
    gt = torch.as_tensor(test_masks)
    inside = (out.coarse_prob * gt).sum() / gt.sum()
    outside = (out.coarse_prob * ~gt).sum() / (~gt).sum()
    assert float(inside - outside) > 0.2, (inside, outside)  # the decoded mask follows the foreground slot


def test_crop_box_contains_the_mask_and_respects_the_clamps():
    r = np.random.default_rng(0)
    masks = torch.zeros(64, 100, 80)
    for i in range(64):
        h, w = r.integers(2, 60), r.integers(2, 50)
        y, x = r.integers(0, 100 - h), r.integers(0, 80 - w)
        masks[i, y:y + h, x:x + w] = 1
    boxes, found = mask_boxes(masks, margin=4.0, min_frac=0.2, max_frac=0.7)
    assert found.all()
    x0, y0, w, h = boxes.unbind(1)
    assert (x0 >= 0).all() and (y0 >= 0).all() and (x0 + w <= 80 + 1e-4).all() and (y0 + h <= 100 + 1e-4).all()
    assert (w >= 16 - 1e-4).all() and (w <= 56 + 1e-4).all() and (h >= 20 - 1e-4).all() and (h <= 70 + 1e-4).all()
    for i in range(64):
        ys, xs = np.nonzero(masks[i].numpy())
        if xs.max() + 1 - xs.min() + 8 <= 56 and ys.max() + 1 - ys.min() + 8 <= 70:  # fits under the clamp
            assert x0[i] <= xs.min() and xs.max() + 1 <= x0[i] + w[i] + 1e-4
            assert y0[i] <= ys.min() and ys.max() + 1 <= y0[i] + h[i] + 1e-4
            crop = crop_resize(masks[i][None, None], boxes[i:i + 1], 48)[0, 0]
            area = float(crop.sum()) * float(w[i] * h[i]) / 48 ** 2  # crop pixels back to image pixels
            assert area == pytest.approx(float(masks[i].sum()), rel=0.08)
    empty, found = mask_boxes(torch.zeros(1, 100, 80), empty_frac=0.5)
    assert not found.any() and torch.allclose(empty[0], torch.tensor([20.0, 25.0, 40.0, 50.0]))


def test_centroid_of_the_crop_maps_back_to_the_global_pixel():
    size, s = 96, 40
    yy, xx = np.mgrid[0:size, 0:size] + 0.5
    for cx, cy, rad in ((30.25, 60.5, 6.0), (70.0, 20.0, 9.0), (10.0, 88.0, 5.0)):
        disc = torch.as_tensor(((xx - cx) ** 2 + (yy - cy) ** 2 <= rad ** 2).astype(np.float32))[None]
        true, _ = mask_centroid(disc)
        box, _ = mask_boxes(disc, margin=5.0)
        crop = crop_resize(disc[:, None], box, s)[:, 0]
        local, _ = mask_centroid(crop)
        back = crop_to_global(local, box, s)
        pixel_at_crop_scale = float(box[0, 2:].max()) / s
        assert float((back - true).abs().max()) <= pixel_at_crop_scale, (back, true)


def test_zero_initialised_spatial_scale_makes_the_anchor_a_no_op():
    anchor = SpatialAnchor(out_dim=16)
    p = torch.rand(5, 2)
    assert torch.equal(anchor(p), torch.zeros(5, 16))
    policy = POLICIES.get("slotflow")(**TINY_POLICY)
    cond = policy.model.cond.eval()
    images = torch.randint(0, 255, (3, 2, 16, 16, 3), dtype=torch.uint8)
    states = torch.rand(3, 2, 7)
    feats = {"slot": torch.randn(3, 32), "centroid": torch.rand(3, 2), "pooled": torch.randn(3, 32)}
    moved = {**feats, "centroid": torch.rand(3, 2)}
    with torch.no_grad():
        assert torch.equal(cond(images, states, feats), cond(images, states, moved))
        cond.anchor.scale.fill_(1.0)
        assert not torch.allclose(cond(images, states, feats), cond(images, states, moved))


def _cond_outputs(name: str):
    policy = POLICIES.get(name)(**TINY_POLICY)
    cond = policy.model.cond.eval()
    if cond.anchor is not None:
        cond.anchor.scale.data.fill_(1.0)  # make the spatial branch live
    torch.manual_seed(0)
    images = torch.randint(0, 255, (3, 2, 16, 16, 3), dtype=torch.uint8)
    states = torch.rand(3, 2, 7)
    base = {"slot": torch.randn(3, 32), "centroid": torch.rand(3, 2), "pooled": torch.randn(3, 32)}
    with torch.no_grad():
        ref = cond(images, states, base)
        return {k: not torch.allclose(ref, cond(images, states, {**base, k: torch.randn_like(v) + 2}))
                for k, v in base.items()}


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_each_variant_differs_from_slotflow_only_where_its_name_says(name):
    full = dataclasses.asdict(POLICIES.get("slotflow")().config)
    variant = dataclasses.asdict(POLICIES.get(name)().config)
    assert {k for k in full if full[k] != variant[k]} == set(VARIANTS[name])
    reads = _cond_outputs(name)
    expected = {"slotflow_spatial_only": {"slot": False, "centroid": True, "pooled": False},
                "slotflow_semantic_only": {"slot": True, "centroid": False, "pooled": False},
                "a2a_mask_pooled": {"slot": False, "centroid": False, "pooled": True}}
    assert reads == expected.get(name, {"slot": True, "centroid": True, "pooled": False}), reads


def test_no_crop_never_runs_the_fine_stage_and_gaussian_init_samples_its_start():
    cfm = CFM(CFMConfig(**TINY_CFM)).eval()
    cfm.fine.forward = lambda tokens: (_ for _ in ()).throw(AssertionError("fine stage ran"))
    out = cfm.encode(torch.randint(0, 255, (2, 32, 32, 3), dtype=torch.uint8), crop=False)
    assert torch.equal(out.mask_prob, out.coarse_prob)
    batch = {"history": torch.rand(2, 8, 7)}
    for name, differs in (("slotflow", False), ("slotflow_gaussian_init", True)):
        model = POLICIES.get(name)(**TINY_POLICY).model
        a = model.start_point(batch, torch.Generator().manual_seed(0))
        b = model.start_point(batch, torch.Generator().manual_seed(1))
        assert (not torch.equal(a, b)) == differs


def test_backbones_pretrained_ones_are_frozen(tmp_path):
    x = torch.rand(2, 3, 64, 64) * 2 - 1
    eff = make_backbone("efficientnet_lite0")
    assert eff(x).shape == (2, 40, 8, 8) and not any(p.requires_grad for p in eff.parameters())
    eff.train()
    assert not eff.training  # BatchNorm statistics stay ImageNet's
    transformers = pytest.importorskip("transformers")
    config = transformers.DINOv3ViTConfig(hidden_size=32, intermediate_size=64, num_hidden_layers=3,
                                          num_attention_heads=2, patch_size=8, image_size=64, num_register_tokens=2)
    transformers.DINOv3ViTModel(config).save_pretrained(tmp_path / "dino")
    dino = make_backbone("dinov3", weights=str(tmp_path / "dino"))
    assert dino(x).shape == (2, 32, 8, 8) and dino.layer == 3
    with pytest.raises(SfbenchError, match="local"):
        make_backbone("dinov3")
    with pytest.raises(SfbenchError, match="cannot load"):
        make_backbone("dinov3", weights=str(tmp_path / "missing"))
    cfm = CFM(CFMConfig(backbone="dinov3", backbone_weights=str(tmp_path / "dino"), slot_dim=32, decoder_hidden=16))
    out = cfm.encode(torch.randint(0, 255, (1, 64, 64, 3), dtype=torch.uint8))
    assert out.slot.shape == (1, 32) and out.mask_prob.shape == (1, 64, 64)


def test_cfm_distillation_resumes_to_the_same_weights(tmp_path, monkeypatch):
    """Killed after its first epoch of two and run again: the weights of a straight two-epoch run."""
    images, masks = synthetic(64, size=16)  # 4 steps per epoch, past the warm-up: the cosine matters
    recipe = Recipe(warmup_steps=1, batch_size=16)
    c = CFMConfig(**TINY_CFM)
    straight = distill_cfm(c, images, masks, tmp_path / "a" / "cfm.safetensors", 2, recipe, progress=False)
    calls, real_loss = [0], CFM.loss

    def dies_in_epoch_two(self, *args, **kwargs):
        calls[0] += 1
        if calls[0] > 4:
            raise KeyboardInterrupt
        return real_loss(self, *args, **kwargs)
    monkeypatch.setattr(CFM, "loss", dies_in_epoch_two)
    with pytest.raises(KeyboardInterrupt):
        distill_cfm(c, images, masks, tmp_path / "b" / "cfm.safetensors", 2, recipe, progress=False)
    monkeypatch.setattr(CFM, "loss", real_loss)
    resumed = distill_cfm(c, images, masks, tmp_path / "b" / "cfm.safetensors", 2, recipe, progress=False)
    a, b = load_cfm(straight).state_dict(), load_cfm(resumed).state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_a_finished_run_asked_for_more_epochs_starts_over(tmp_path, capfd):
    """A one-epoch CFM is not continued into a two-epoch one (its cosine schedule ended at epoch 1):
    asked for two, it is trained from the start and equals a straight two-epoch run."""
    images, masks = synthetic(64, size=16)
    recipe = Recipe(warmup_steps=1, batch_size=16)
    c = CFMConfig(**TINY_CFM)
    straight = distill_cfm(c, images, masks, tmp_path / "a" / "cfm.safetensors", 2, recipe, progress=False)
    distill_cfm(c, images, masks, tmp_path / "b" / "cfm.safetensors", 1, recipe, progress=False)
    longer = distill_cfm(c, images, masks, tmp_path / "b" / "cfm.safetensors", 2, recipe, progress=False)
    assert "planned for 1 epochs, not 2; training from the start" in capfd.readouterr().err
    a, b = load_cfm(straight).state_dict(), load_cfm(longer).state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert sum(1 for _ in (tmp_path / "b" / "cfm.log.jsonl").open()) == 2  # the log is the new run's


def test_two_stage_training_reuses_the_cfm_and_round_trips(tmp_path):
    from robustbench_sf.train.checkpoint import load_policy
    from robustbench_sf.train.demos import generate_demos
    from robustbench_sf.train.training import train_policy

    data = tmp_path / "demos"
    generate_demos("close_box", 2, data, image_size=32, progress=False)
    ckpt = train_policy("slotflow", "close_box", "test", epochs=1, out=tmp_path / "slotflow_test.safetensors",
                        data=data, progress=False)
    cfm_files = sorted(tmp_path.glob("cfm_*_test.safetensors"))
    assert len(cfm_files) == 1
    stamp = cfm_files[0].stat().st_mtime_ns
    train_policy("slotflow_no_crop", "close_box", "test", epochs=1, out=tmp_path / "nocrop_test.safetensors",
                 data=data, progress=False)
    assert cfm_files[0].stat().st_mtime_ns == stamp  # same CFM config + data: reused, not re-distilled
    policy = load_policy(ckpt, expect="slotflow")
    window = {"images": np.zeros((2, 32, 32, 3), np.uint8), "states": np.zeros((2, 7), np.float32),
              "history": np.zeros((8, 7), np.float32)}
    a = policy.act(window, np.random.default_rng(0))
    b = load_policy(ckpt).act(window, np.random.default_rng(0))
    np.testing.assert_array_equal(a, b)
    meta = json.loads((tmp_path / "slotflow_test.log.jsonl").read_text().splitlines()[-1])
    assert "gate" in meta and 0 < meta["gate"] < 1


def _records(rates: dict):
    import pandas as pd
    rows = []
    for (policy, condition), successes in rates.items():
        rows += [{"task": "close_box", "policy": policy, "condition": condition, "seed": 42, "episode": i,
                  "success": bool(s)} for i, s in enumerate(successes)]
    return pd.DataFrame(rows)


def test_ablation_and_controlled_tables_pick_and_order_their_rows():
    from robustbench_sf.analysis.render import improvement_markdown, to_latex, to_markdown
    from robustbench_sf.analysis.tables import build_table
    frame = _records({("a2a", "level1"): [1, 0], ("slotflow", "level1"): [1, 1], ("vita", "level1"): [1, 1],
                      ("slotflow_gaussian_init", "level1"): [0, 1], ("slotflow_semantic_only", "level0"): [1, 1]})
    controlled = build_table(frame, "close_box", "controlled")
    assert [r[0] for r in controlled["rows"]] == ["a2a", "slotflow_gaussian_init", "slotflow"]
    ablation = build_table(frame, "close_box", "ablation")
    assert [r[0] for r in ablation["rows"]] == ["a2a", "slotflow_semantic_only", "slotflow"]
    md = to_markdown(ablation)
    assert "| Method | Steps | Backbone | Semantic | Spatial | Level 0 |" in md
    assert "| slotflow_semantic_only | 6 | profile | yes | - | 100 |" in md
    assert "\\checkmark" in to_latex(ablation)
    assert improvement_markdown(controlled, "slotflow", "a2a").startswith("| Improvement (slotflow - a2a) | | +50 |")
    with pytest.raises(SfbenchError, match="no records of the policies"):
        build_table(_records({("vita", "level1"): [1]}), "close_box", "controlled")


def test_cfm_eval_command_reports_and_draws(tmp_path):
    from typer.testing import CliRunner

    from robustbench_sf.cli import app
    runner = CliRunner()
    res = runner.invoke(app, ["cfm-eval", "--checkpoint", str(tmp_path / "none.safetensors")])
    assert res.exit_code == 2 and "no checkpoint" in res.output
    ckpt = tmp_path / "sf.safetensors"
    res = runner.invoke(app, ["train", "--task", "close_box", "--policy", "slotflow", "--profile", "test",
                              "--data", str(tmp_path / "demos"), "--out", str(ckpt), "--set", "crop_min=0.3"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["cfm-eval", "--checkpoint", str(ckpt), "-c", "level0", "-c", "pos", "--episodes", "1",
                              "--every", "15", "--out", str(tmp_path / "o.png"), "--table", str(tmp_path / "t.md")])
    assert res.exit_code == 0, res.output
    lines = (tmp_path / "t.md").read_text().splitlines()
    assert lines[2].startswith("| level0 |") and lines[3].startswith("| pos |")
    iou = float(lines[2].split("|")[3])
    assert 0.0 <= iou <= 1.0 and (tmp_path / "o.png").exists()
    res = runner.invoke(app, ["train", "--policy", "slotflow", "--set", "nope=1"])
    assert res.exit_code == 2 and "config fields" in res.output


def test_recovery_plot_from_displacement_records(tmp_path):
    from robustbench_sf.analysis.plots import plot_recovery
    frame = _records({("a2a", "level0"): [1, 1], ("a2a", "displace_5cm"): [1, 0], ("a2a", "displace_15cm"): [0, 0],
                      ("slotflow", "displace_15cm"): [1, 0]})
    assert plot_recovery(frame, "close_box", tmp_path / "r.png").stat().st_size > 1000
    with pytest.raises(SfbenchError, match="no records of a mid-rollout perturbation"):
        plot_recovery(_records({("a2a", "level0"): [1]}), "close_box", tmp_path / "x.png")


def test_cfm_background_augmentation_never_uses_an_evaluation_texture_family():
    import torch

    from robustbench_sf.perturbations.textures import KINDS
    from robustbench_sf.policies.slotflow import augment
    assert not set(augment.FAMILIES) & set(KINDS)
    g = torch.Generator().manual_seed(0)
    images = torch.rand(64, 3, 16, 16) * 2 - 1
    masks = torch.zeros(64, 1, 16, 16)
    masks[:, :, 4:8, 4:8] = 1
    out = augment.replace_background(images, masks, g, p=1.0)
    torch.testing.assert_close(out[:, :, 4:8, 4:8], images[:, :, 4:8, 4:8])  # the target is never touched
    changed = (out != images).flatten(1).any(1)
    assert changed.all()
    # "other frame" backgrounds are another sample's pixels, upside down and mirrored
    others = images.roll(1, 0).flip(-1, -2)
    from_other = (out[:, :, 0, 0] == others[:, :, 0, 0]).all(1)
    assert 0 < int(from_other.sum()) < 64


def test_a_cfm_of_another_length_has_its_own_file(tmp_path):
    """``--set cfm_epochs=4`` distils beside the profile's CFM, never into (or out of) its file."""
    from robustbench_sf.policies.slotflow.distill import cfm_path
    c = CFMConfig(**TINY_CFM)
    default, short = cfm_path(tmp_path, c, "quick", "abcdef0"), cfm_path(tmp_path, c, "quick", "abcdef0", epochs=4)
    assert default != short and short.name.endswith("_abcdef_e4_quick.safetensors")
    assert default.name.endswith("_abcdef_quick.safetensors")


def test_a_blind_slotflow_training_batch_carries_nothing_from_the_image(tmp_path):
    """``--set blind=true``: no CFM distillation on the frames and a cache of grey-frame features,
    so two demo sets that differ only in their images give identical training inputs."""
    from types import SimpleNamespace

    from robustbench_sf.protocol.profiles import get_profile

    cls = POLICIES.get("slotflow")
    prof = get_profile("test")
    rng = np.random.default_rng(0)
    caches = []
    for seed in (0, 1):
        torch.manual_seed(0)
        policy = cls(**{**prof.policy_overrides(cls), "blind": True})
        images = np.random.default_rng(seed).integers(0, 256, (6, 32, 32, 3), dtype=np.uint8)
        ds = SimpleNamespace(images=images, masks=images[..., 0] > 128)
        policy.prepare_training(ds, tmp_path / f"ck{seed}.safetensors", prof, Recipe(), progress=False)
        window = {"images": images[None, :2], "states": rng.normal(size=(1, 2, 7)).astype(np.float32),
                  "history": np.zeros((1, 8, 7), np.float32), "obs_index": np.array([[0, 1]])}
        batch = policy.to_batch(window)
        assert (batch["images"] == 128).all()
        caches.append({k: v.clone() for k, v in policy._cache.items()})
    assert not list(tmp_path.glob("*cfm*"))  # nothing distilled
    for k in caches[0]:
        assert torch.equal(caches[0][k], caches[1][k]), k

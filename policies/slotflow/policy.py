"""SlotFlow: A2A flow matching conditioned on object-centric CFM features, and its ablations.

Condition (every field (B, cond_dim)):
    c_img   = ImgProj(per-frame image features of the n_obs frames)        global view
    c_state = StateProj(states of the n_obs frames)                         the real state
    c_slot  = g * SlotMLP(Adapter(slot)),  g = sigmoid(Gate(slot))          "what" (semantic)
    c_geo   = SpatialAnchor(centroid)       (zero at initialisation)        "where" (spatial)
    c_fuse  = FuseMLP([c_img, c_state, c_slot + c_geo])                     the flow net's condition
The flow starts at the encoded history (A2A). The CFM runs on the newest frame and is frozen in
stage 2; during training its outputs for every demo frame are computed once
(``prepare_training``), so stage 2 costs what A2A costs. Modality dropout drops c_img and
c_slot + c_geo per sample (p = visual_dropout); FuseMLP has dropout fuse_dropout. Extra loss:
w_gate (1 - mean g)^2 + w_feat mean(c_slot^2).

Variants are explicit subclasses of ``SlotFlowVariant`` that pin config fields (``pinned_config``), nothing else.
"""
from __future__ import annotations

from contextlib import nullcontext
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from robustbench_sf.policies.a2a import A2AConfig, A2AModel, A2APolicy
from robustbench_sf.policies.nn.encoders import IMAGE_ENCODERS, image_to_tensor
from robustbench_sf.policies.slotflow.anchor import SpatialAnchor
from robustbench_sf.policies.slotflow.cfm import CFM, CFMConfig, CFMOutput
from robustbench_sf.registry import POLICIES
from robustbench_sf.util.progress import progress_bar

SEMANTIC_MODES = ("slot", "none", "mask_pooled")
CACHE_FIELDS = ("slot", "centroid", "pooled")


@dataclass(frozen=True)
class SlotFlowConfig(A2AConfig):
    # CFM (see CFMConfig)
    backbone: str = "cnn"
    """CFM backbone: cnn (CPU default) | resnet18 | efficientnet_lite0 (pretrained, frozen) | dinov3 (local dir)."""
    backbone_weights: str | None = None
    cfm_width: int = 128
    cfm_input: int = 0
    slot_dim: int = 256
    n_slots: int = 2
    slot_iters: int = 3
    decoder_hidden: int = 64
    crop_margin_px: float = 30.0
    crop_min: float = 0.2
    crop_max: float = 0.7
    mask_threshold: float = 0.5
    cfm_epochs: int = 0
    """Distillation epochs; 0 = the profile's epochs."""
    # conditioning
    crop: bool = True
    """Cascade on (fine stage on the crop); False = single stage on the full image (no_crop)."""
    semantic: str = "slot"
    """slot (SlotFlow) | none (spatial-only) | mask_pooled (backbone tokens pooled under the coarse mask)."""
    spatial: bool = True
    anchor_freqs: int = 8
    anchor_max_freq: float = 16.0
    anchor_gain: float = 1.0
    """The anchor's zero-initialised scale enters as gain * scale. 1 = the paper. Adam moves a
    parameter by about lr per step, so at lr 1e-4 the scale cannot pass ~0.1 in a CPU budget of
    ~1k steps; a larger gain lets the spatial branch grow within a short budget."""
    visual_dropout: float = 0.15
    fuse_dropout: float = 0.1
    w_gate: float = 1e-4
    w_feat: float = 1e-4

    def cfm_config(self) -> CFMConfig:
        return CFMConfig(backbone=self.backbone, backbone_weights=self.backbone_weights, width=self.cfm_width,
                         input_size=self.cfm_input, slot_dim=self.slot_dim, n_slots=self.n_slots,
                         slot_iters=self.slot_iters, decoder_hidden=self.decoder_hidden,
                         crop_margin_px=self.crop_margin_px, crop_min=self.crop_min, crop_max=self.crop_max,
                         mask_threshold=self.mask_threshold)


def _mlp(i: int, o: int, dropout: float = 0.0) -> nn.Sequential:
    return nn.Sequential(nn.Linear(i, o), nn.Mish(), nn.Dropout(dropout), nn.Linear(o, o))


class ObjectCentricCondition(nn.Module):
    """(images, states, CFM features) -> c_fuse (B, cond_dim); see the module docstring."""

    def __init__(self, c: SlotFlowConfig, pooled_dim: int):
        super().__init__()
        if c.semantic not in SEMANTIC_MODES:
            raise ValueError(f"semantic must be one of {SEMANTIC_MODES}, got {c.semantic!r}")
        self.c = c
        d = c.cond_dim
        self.image = IMAGE_ENCODERS[c.encoder](out_dim=c.feat_dim, pool=c.pool)
        self.img_proj = _mlp(c.n_obs_steps * c.feat_dim, d)
        self.state_proj = _mlp(c.n_obs_steps * 7, d)
        if c.semantic == "slot":
            self.adapter = nn.Sequential(nn.LayerNorm(c.slot_dim), nn.Linear(c.slot_dim, c.slot_dim), nn.GELU())
            self.gate = nn.Linear(c.slot_dim, 1)
            self.slot_mlp = _mlp(c.slot_dim, d)
        elif c.semantic == "mask_pooled":
            self.pooled_mlp = nn.Sequential(nn.LayerNorm(pooled_dim), _mlp(pooled_dim, d))
        self.anchor = SpatialAnchor(d, c.anchor_freqs, c.anchor_max_freq, c.anchor_gain) if c.spatial else None
        self.fuse = _mlp(3 * d, d, c.fuse_dropout)
        self.aux: dict[str, torch.Tensor] = {}

    def object_term(self, feats: dict[str, torch.Tensor], like: torch.Tensor) -> torch.Tensor:
        """c_slot + c_geo (B, cond_dim); records the gate and c_slot for the regulariser."""
        c, out = self.c, torch.zeros_like(like)
        if c.semantic == "slot":
            s = self.adapter(feats["slot"])
            g = torch.sigmoid(self.gate(s))
            c_slot = g * self.slot_mlp(s)
            self.aux = {"gate": g, "c_slot": c_slot}
            out = out + c_slot
        elif c.semantic == "mask_pooled":
            c_slot = self.pooled_mlp(feats["pooled"])
            self.aux = {"c_slot": c_slot}
            out = out + c_slot
        if self.anchor is not None:
            out = out + self.anchor(feats["centroid"])
        return out

    def forward(self, images, states, feats):
        b, t = images.shape[:2]
        f = self.image(image_to_tensor(images.flatten(0, 1))).view(b, -1)
        c_img, c_state = self.img_proj(f), self.state_proj(states.flatten(1))
        c_obj = self.object_term(feats, c_img)
        if self.training and self.c.visual_dropout > 0:
            keep = (torch.rand(b, 2, device=c_img.device) >= self.c.visual_dropout).to(c_img.dtype)
            c_img, c_obj = c_img * keep[:, :1], c_obj * keep[:, 1:]
        return self.fuse(torch.cat([c_img, c_state, c_obj], dim=-1))


class SlotFlowModel(A2AModel):
    def __init__(self, c: SlotFlowConfig):
        super().__init__(c)
        self.cfm = CFM(c.cfm_config()).requires_grad_(False)
        self.cond = ObjectCentricCondition(c, self.cfm.backbone.out_channels)

    def build_obs(self, c):
        return None  # the object-centric condition (``self.cond``) replaces A2A's observation encoder

    def train(self, mode: bool = True):
        super().train(mode)
        self.cfm.eval()  # frozen in stage 2
        return self

    def cfm_features(self, images: torch.Tensor) -> dict[str, torch.Tensor]:
        """Newest frame of images (B, T, H, W, 3) uint8 -> {slot, centroid, pooled}."""
        out: CFMOutput = self.cfm.encode(images[:, -1], crop=self.c.crop)
        return {k: getattr(out, k) for k in CACHE_FIELDS}

    feature_edit = None
    """Optional hook {slot, centroid, pooled} -> edited dict (``sfbench probe``); None in use."""

    def start_and_cond(self, batch, generator=None):
        feats = batch.get("cfm") or self.cfm_features(batch["images"])
        if self.feature_edit is not None:
            feats = self.feature_edit(dict(feats))
        return self.start_point(batch, generator), self.cond(batch["images"], batch["states"], feats)

    def loss(self, batch):
        total, parts = super().loss(batch)
        aux = self.cond.aux
        if "gate" in aux:
            reg = self.c.w_gate * (1 - aux["gate"].mean()).pow(2)
            parts["gate"] = aux["gate"].mean().item()
            total = total + reg
        if "c_slot" in aux:
            total = total + self.c.w_feat * aux["c_slot"].pow(2).mean()
        return total, parts


class SlotFlowPolicy(A2APolicy):
    """Full SlotFlow (two-stage training: CFM distillation, then the policy with the CFM frozen)."""

    name = "slotflow"
    config_cls = SlotFlowConfig
    extra_training_stage = "SlotFlow's CFM stage"
    """What ``reproduce``'s estimate line adds after the training time (not estimated there)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._cache: dict[str, torch.Tensor] | None = None

    def build_model(self):
        return SlotFlowModel(self.config)

    def extra_probes(self) -> dict:
        """``sfbench probe`` edits of the CFM features: the anchor point moved by 10 % of the image
        (x), and the object slot (and mask-pooled feature) of another frame."""
        out = {}
        if self.config.spatial:
            out["anchor shifted 10 % of the image"] = lambda f: {
                **f, "centroid": f["centroid"] + f["centroid"].new_tensor([0.1, 0.0])}
        if self.config.semantic != "none":
            out["object slot of another frame"] = lambda f: {**f, "slot": f["slot"].roll(1, 0),
                                                             "pooled": f["pooled"].roll(1, 0)}
        return out

    @classmethod
    def traits(cls, config: dict | None = None) -> dict:
        c = cls.config_of(config)
        return {**super().traits(config), "semantic": c.semantic == "slot", "spatial": c.spatial}

    def prepare_training(self, ds, out: Path, profile, recipe, progress: bool = True, dataset_hash: str = "") -> None:
        """Stage 1 (distil or reuse the CFM), load it frozen, and cache its outputs per demo frame.
        A blind variant never sees the image, here either: no distillation (the CFM keeps its seeded
        initialisation, which the checkpoint stores) and the cache holds the features of grey frames,
        exactly what evaluation computes."""
        from robustbench_sf.policies.slotflow.distill import cfm_path, distill_cfm, load_cfm
        from robustbench_sf.policies.torch_policy import BLIND_GREY

        c = self.config
        if c.blind:
            self.model.cfm.requires_grad_(False).eval()
            self._cache = self.cfm_cache(np.full_like(ds.images, BLIND_GREY), progress)
            return
        epochs = c.cfm_epochs or profile.epochs
        path = cfm_path(Path(out).parent, c.cfm_config(), profile.name, dataset_hash,
                        epochs=None if epochs == profile.epochs else epochs)
        distill_cfm(c.cfm_config(), ds.images, ds.masks, path, epochs, recipe, dataset_hash,
                    device=str(self.device), progress=progress)
        self.model.cfm.load_state_dict(load_cfm(path, str(self.device)).state_dict())
        self.model.cfm.requires_grad_(False).eval()
        self._cache = self.cfm_cache(ds.images, progress)

    @torch.no_grad()
    def cfm_cache(self, images: np.ndarray, progress: bool = True, batch: int = 64) -> dict[str, torch.Tensor]:
        """CFM features of every frame (N, H, W, 3) -> {field: (N, ...)} on the device."""
        chunks: dict[str, list] = {k: [] for k in CACHE_FIELDS}
        bar = progress_bar(progress)
        with bar or nullcontext():
            job = bar.add_task("CFM features of the demo frames", total=len(images), info="") if bar else None
            for s in range(0, len(images), batch):
                ims = torch.as_tensor(images[s:s + batch], device=self.device)[:, None]
                for k, v in self.model.cfm_features(ims).items():
                    chunks[k].append(v)
                if bar:
                    bar.update(job, advance=len(ims))
        return {k: torch.cat(v) for k, v in chunks.items()}

    def to_batch(self, windows: dict) -> dict:
        batch = super().to_batch(windows)
        if self._cache is not None and "obs_index" in windows:
            idx = torch.as_tensor(np.asarray(windows["obs_index"])[:, -1], device=self.device)
            batch["cfm"] = {k: v[idx] for k, v in self._cache.items()}
        return batch


POLICIES.register("slotflow")(SlotFlowPolicy)


class SlotFlowVariant(SlotFlowPolicy):
    """Base of the paper's SlotFlow ablations: each pins only the config fields its name says
    (``pinned_config``); the protocol lists which tables it is a row of."""

    ablation = True


@POLICIES.register("slotflow_gaussian_init")
class SlotFlowGaussianInit(SlotFlowVariant):
    """The flow starts from Gaussian noise instead of the encoded action history."""

    name = "slotflow_gaussian_init"
    pinned_config = {"start_mode": "gaussian"}


@POLICIES.register("slotflow_spatial_only")
class SlotFlowSpatialOnly(SlotFlowVariant):
    """Only the spatial anchor of the object: no semantic slot term."""

    name = "slotflow_spatial_only"
    pinned_config = {"semantic": "none"}


@POLICIES.register("slotflow_semantic_only")
class SlotFlowSemanticOnly(SlotFlowVariant):
    """Only the object slot: no spatial anchor."""

    name = "slotflow_semantic_only"
    pinned_config = {"spatial": False}


@POLICIES.register("slotflow_no_crop")
class SlotFlowNoCrop(SlotFlowVariant):
    """The fine stage sees the whole image instead of the foveated crop."""

    name = "slotflow_no_crop"
    pinned_config = {"crop": False}


@POLICIES.register("a2a_mask_pooled")
class A2AMaskPooled(SlotFlowVariant):
    """A2A conditioned on mask-pooled backbone features: no slot, no anchor, no crop."""

    name = "a2a_mask_pooled"
    pinned_config = {"semantic": "mask_pooled", "spatial": False, "crop": False}


@POLICIES.register("slotflow_effnet")
class SlotFlowEffNet(SlotFlowVariant):
    """SlotFlow on the second backbone (frozen ImageNet EfficientNet-lite0 features + trainable head)."""

    name = "slotflow_effnet"
    pinned_config = {"encoder": "efficientnet_lite0"}


VARIANTS: dict[str, dict] = {cls.name: cls.pinned_config for cls in SlotFlowVariant.__subclasses__()}
"""Variant name -> the SlotFlowConfig fields it changes (and nothing else)."""


@POLICIES.register("a2a_effnet")
class A2AEffNetPolicy(A2APolicy):
    """A2A on the second backbone (frozen ImageNet EfficientNet-lite0 features + trainable head)."""

    name = "a2a_effnet"
    ablation = True
    pinned_config = {"encoder": "efficientnet_lite0"}

"""The Cascaded Foveated Module: coarse slots + mask on the full image, a crop around the coarse
mask, fine slots + mask on the crop, and the fine mask's centroid mapped back to the image.

    CFM.encode(images uint8 (B, H, W, 3)) -> CFMOutput (see its fields)
    CFM.loss(images uint8 (B, H, W, 3), masks bool (B, H, W), epoch: float, generator) -> (loss, parts)

Both stages share the backbone and have their own slot attention and mask decoder. The coarse
input is the camera image resized to ``input_size``; the fine input is a crop of the
full-resolution camera image resized to ``input_size``. Which of the N slots is the foreground is
counted during distillation (the slot whose attention mass falls most inside the target mask) and
kept in the buffer ``fg_votes`` (stage, slot), so inference needs no mask.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from robustbench_sf.policies.nn.encoders import image_to_tensor
from robustbench_sf.policies.slotflow import augment
from robustbench_sf.policies.slotflow.backbones import make_backbone
from robustbench_sf.policies.slotflow.cascade import crop_resize, crop_to_global, mask_boxes, mask_centroid
from robustbench_sf.policies.slotflow.mask_decoder import MaskDecoder
from robustbench_sf.policies.slotflow.slot_attention import SlotAttention

REFERENCE_SIDE = 448.0  #: the image side the paper's 30 px crop margin refers to


@dataclass(frozen=True)
class CFMConfig:
    backbone: str = "cnn"
    backbone_weights: str | None = None
    width: int = 128
    """Channels of the trainable backbones."""
    input_size: int = 0
    """Side (pixels) of the coarse input and of the resized crop; 0 = the camera image side."""
    slot_dim: int = 256
    n_slots: int = 2
    slot_iters: int = 3
    decoder_hidden: int = 64
    crop_margin_px: float = 30.0
    """Crop margin at 448 px; scaled with the camera side."""
    crop_min: float = 0.2
    crop_max: float = 0.7
    mask_threshold: float = 0.5
    # distillation loss weights (paper appendix)
    w_attn: float = 2.0
    w_bg: float = 0.4
    w_mass: float = 1.0
    w_ent: float = 0.01
    w_feat: float = 0.5
    w_cons: float = 0.2
    w_mask: float = 1.5
    warmup_epochs: float = 2.0
    bg_replace_p: float = 0.5

    def key(self) -> str:
        """Short hash of everything that changes the trained CFM (names the CFM checkpoint)."""
        return hashlib.blake2b(json.dumps(dataclasses.asdict(self), sort_keys=True).encode(),
                               digest_size=3).hexdigest()


@dataclass
class CFMOutput:
    slot: torch.Tensor  #: (B, D) foreground slot of the stage used (fine, or coarse without crop)
    centroid: torch.Tensor  #: (B, 2) foreground centroid (x, y) normalised by the image side, [0, 1]
    mass: torch.Tensor  #: (B,) predicted foreground area, pixels of the full image
    box: torch.Tensor  #: (B, 4) crop box (x0, y0, w, h), full-image pixels
    coarse_prob: torch.Tensor  #: (B, H, W) coarse foreground probability, full-image pixels
    mask_prob: torch.Tensor  #: (B, H, W) the used stage's foreground probability in full-image pixels
    pooled: torch.Tensor  #: (B, C) backbone tokens pooled under the coarse mask (a2a_mask_pooled)


def dice_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """1 - Dice over the trailing dims; pred, target (B, ...) in [0, 1]."""
    p, t = pred.flatten(1), target.flatten(1)
    return (1 - (2 * (p * t).sum(1) + 1) / (p.sum(1) + t.sum(1) + 1)).mean()


class Stage(nn.Module):
    """Slot attention + mask decoder over one stage's tokens."""

    def __init__(self, c: CFMConfig, token_dim: int):
        super().__init__()
        self.slots = SlotAttention(token_dim, c.slot_dim, c.n_slots, c.slot_iters)
        self.decoder = MaskDecoder(c.slot_dim, token_dim, c.decoder_hidden)
        self.feat_dec = nn.Linear(c.slot_dim, token_dim)
        self.register_buffer("fg_votes", torch.zeros(c.n_slots))

    def fg_index(self) -> int:
        return int(self.fg_votes.argmax())

    def forward(self, tokens: torch.Tensor):
        """tokens (B, C, h, w) -> slots (B, K, D), attn (B, K, h*w)."""
        return self.slots(tokens.flatten(2).transpose(1, 2))


class CFM(nn.Module):
    def __init__(self, c: CFMConfig):
        super().__init__()
        self.c = c
        self.backbone = make_backbone(c.backbone, c.width, c.backbone_weights)
        ch = self.backbone.out_channels
        self.coarse, self.fine = Stage(c, ch), Stage(c, ch)

    # ----- inference -------------------------------------------------------------------------
    def _size(self, h: int) -> int:
        return self.c.input_size or h

    @torch.no_grad()
    def encode(self, images: torch.Tensor, crop: bool = True) -> CFMOutput:
        x = image_to_tensor(images)
        b, _, hh, ww = x.shape
        s = self._size(hh)
        x_in = x if s == hh else F.interpolate(x, size=(s, s), mode="bilinear", align_corners=False, antialias=True)
        tok = self.backbone(x_in)
        slots, _ = self.coarse(tok)
        fg = self.coarse.fg_index()
        logits = self.coarse.decoder(slots[:, fg], tok)
        coarse_prob = torch.sigmoid(F.interpolate(logits[:, None], size=(hh, ww), mode="bilinear",
                                                  align_corners=False))[:, 0]
        tok_prob = torch.sigmoid(logits).flatten(1)
        pooled = (tok.flatten(2) * tok_prob[:, None]).sum(-1) / tok_prob.sum(-1, keepdim=True).clamp(min=1e-3)
        margin = self.c.crop_margin_px * hh / REFERENCE_SIDE
        box, _ = mask_boxes(coarse_prob, self.c.mask_threshold, margin, self.c.crop_min, self.c.crop_max)
        if not crop:
            centroid, mass = mask_centroid(coarse_prob)
            return CFMOutput(slots[:, fg], centroid / x.new_tensor([ww, hh]), mass, box, coarse_prob, coarse_prob,
                             pooled)
        crops = crop_resize(x, box, s)
        tok_f = self.backbone(crops)
        slots_f, _ = self.fine(tok_f)
        fgf = self.fine.fg_index()
        logits_f = self.fine.decoder(slots_f[:, fgf], tok_f)
        fine_prob = torch.sigmoid(F.interpolate(logits_f[:, None], size=(s, s), mode="bilinear",
                                                align_corners=False))[:, 0]
        p_local, mass_local = mask_centroid(fine_prob)
        centroid = crop_to_global(p_local, box, s)
        mass = mass_local * box[:, 2] * box[:, 3] / (s * s)
        return CFMOutput(slots_f[:, fgf], centroid / x.new_tensor([ww, hh]), mass, box, coarse_prob,
                         paste_back(fine_prob, box, hh, ww), pooled)

    # ----- distillation ----------------------------------------------------------------------
    def _stage_loss(self, stage: Stage, tokens, m_img, w_warm: float, target_tokens=None):
        """Losses of one stage; m_img (B, 1, S, S) in {0, 1}; ``target_tokens`` (B, C, h, w): the
        feature-reconstruction target from the EMA backbone (None: these tokens, detached).
        Returns (loss, parts, fg slots)."""
        c = self.c
        slots, attn = stage(tokens)
        b, k, n = attn.shape
        h, w = tokens.shape[2:]
        m = F.adaptive_avg_pool2d(m_img, (h, w)).flatten(1)  # (B, N) fraction of each token on the target
        mass_in = (attn * m[:, None]).sum(-1) / attn.sum(-1).clamp(min=1e-6)  # (B, K)
        fg = mass_in.argmax(dim=1)
        with torch.no_grad():
            stage.fg_votes += torch.bincount(fg, minlength=k).to(stage.fg_votes)
        rows = torch.arange(b, device=attn.device)
        a_f = attn[rows, fg]
        a_b = 1 - a_f  # every other slot is background
        inside, outside = m.sum(1).clamp(min=1e-6), (1 - m).sum(1).clamp(min=1e-6)
        l_attn = dice_loss(a_f, m)
        l_bg = ((a_f * (1 - m)).sum(1) / outside + (a_b * m).sum(1) / inside).mean()
        mass_f = (a_f * m).sum(1) / a_f.sum(1).clamp(min=1e-6)
        mass_b = (a_b * (1 - m)).sum(1) / a_b.sum(1).clamp(min=1e-6)
        l_mass = (1 - 0.5 * (mass_f + mass_b)).mean()
        l_ent = -(attn * attn.clamp(min=1e-8).log()).sum(1).mean()
        ref = tokens if target_tokens is None else target_tokens
        target = F.layer_norm(ref.flatten(2).transpose(1, 2), (ref.shape[1],)).detach()  # (B, N, C), frozen
        recon = torch.einsum("bkn,bkc->bnc", attn, stage.feat_dec(slots))
        err = (recon - target).pow(2).mean(-1)
        l_feat = ((err * m).sum(1) / inside).mean()  # the foreground only (appendix)
        fg_slot = slots[rows, fg]
        logits = F.interpolate(stage.decoder(fg_slot, tokens)[:, None], size=m_img.shape[-2:], mode="bilinear",
                               align_corners=False)
        l_mask = F.binary_cross_entropy_with_logits(logits, m_img) + dice_loss(torch.sigmoid(logits), m_img)
        total = (w_warm * (c.w_attn * l_attn + c.w_bg * l_bg) + c.w_mass * l_mass + c.w_ent * l_ent
                 + c.w_feat * l_feat + c.w_mask * l_mask)
        parts = {"attn": l_attn.item(), "bg": l_bg.item(), "mass": l_mass.item(), "ent": l_ent.item(),
                 "feat": l_feat.item(), "mask": l_mask.item()}
        return total, parts, fg_slot

    def loss(self, images: torch.Tensor, masks: torch.Tensor, epoch: float, g: torch.Generator,
             target_backbone: nn.Module | None = None):
        """Two augmented views sharing one geometry, both stages, one batched backbone pass each.

        Augmented at the camera's resolution; the coarse stage sees the views resized to the input
        side, the fine stage crops cut from the full-resolution views with boxes in camera pixels,
        exactly as ``encode`` runs. ``target_backbone`` (the EMA CFM's) gives the frozen
        feature-reconstruction target of a trainable backbone."""
        c = self.c
        x = image_to_tensor(images)
        m = masks.float()[:, None]
        hh = x.shape[-1]
        s = self._size(hh)
        x, m = augment.geometric(x, m, g)
        views = [augment.photometric(augment.replace_background(x, m, g, c.bg_replace_p), g) for _ in range(2)]
        xv_full, mv_full = torch.cat(views), torch.cat([m, m])
        xv, mv = xv_full, mv_full
        if s != hh:
            xv = F.interpolate(xv_full, size=(s, s), mode="bilinear", align_corners=False, antialias=True)
            mv = (F.interpolate(mv_full, size=(s, s), mode="area") > 0.5).float()
        w_warm = min(1.0, epoch / c.warmup_epochs) if c.warmup_epochs > 0 else 1.0
        total, parts, fg_c = self._stage_loss(self.coarse, self.backbone(xv), mv, w_warm,
                                              self._target(target_backbone, xv))
        # fine stage on boxes from the true mask, margins jittered so it tolerates coarse errors
        b = m.shape[0]
        jitter = 0.5 + torch.rand(b, generator=g, device=x.device)
        margin = c.crop_margin_px * hh / REFERENCE_SIDE
        boxes, _ = mask_boxes(m[:, 0], 0.5, margin * jitter, c.crop_min, c.crop_max)
        boxes = torch.cat([boxes, boxes])
        crops = crop_resize(xv_full, boxes, s)
        m_crop = (crop_resize(mv_full, boxes, s) > 0.5).float()
        fine_total, fine_parts, fg_f = self._stage_loss(self.fine, self.backbone(crops), m_crop, w_warm,
                                                        self._target(target_backbone, crops))
        l_cons = (2 - F.cosine_similarity(fg_c[:b], fg_c[b:]).mean() - F.cosine_similarity(fg_f[:b], fg_f[b:]).mean())
        total = total + fine_total + c.w_cons * l_cons
        out = {f"coarse_{k}": v for k, v in parts.items()}
        out.update({f"fine_{k}": v for k, v in fine_parts.items()})
        out["cons"] = l_cons.item()
        return total, out

    def _target(self, target_backbone: nn.Module | None, x: torch.Tensor) -> torch.Tensor | None:
        """Frozen reconstruction target tokens for input ``x``: the EMA backbone's, for a trainable
        backbone; None (= the tokens themselves, detached) for a frozen one or without an EMA."""
        if target_backbone is None or not any(p.requires_grad for p in self.backbone.parameters()):
            return None
        with torch.no_grad():
            return target_backbone(x)


def paste_back(prob: torch.Tensor, box: torch.Tensor, hh: int, ww: int) -> torch.Tensor:
    """A crop-space map (B, S, S) -> (B, hh, ww) full-image pixels (zero outside the crop box)."""
    b = prob.shape[0]
    xs = torch.arange(ww, device=prob.device, dtype=prob.dtype) + 0.5
    ys = torch.arange(hh, device=prob.device, dtype=prob.dtype) + 0.5
    u = ((xs[None] - box[:, 0:1]) / box[:, 2:3]) * 2 - 1  # (B, W) in the crop's [-1, 1]
    v = ((ys[None] - box[:, 1:2]) / box[:, 3:4]) * 2 - 1  # (B, H)
    grid = torch.stack([u[:, None, :].expand(b, hh, ww), v[:, :, None].expand(b, hh, ww)], dim=-1)
    return F.grid_sample(prob[:, None], grid, mode="bilinear", padding_mode="zeros", align_corners=False)[:, 0]

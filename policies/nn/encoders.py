"""Observation encoders: per-frame image features + state over n_obs_steps -> one condition vector.

Images come in as uint8 (B, T, H, W, 3); they are scaled to [-1, 1] here.
"""
from __future__ import annotations

import torch
from torch import nn

POOLS = ("spatial_softmax", "avg")


class SpatialSoftmax(nn.Module):
    """Feature map -> keypoints: (N, C, h, w) -> (N, 2K), the expected (x, y) in [-1, 1] of each of
    K learned 1x1-conv maps under a softmax over positions (Levine et al. 2016; robomimic)."""

    def __init__(self, channels: int, keypoints: int = 32):
        super().__init__()
        self.proj = nn.Conv2d(channels, keypoints, 1)
        self.out_dim = 2 * keypoints

    def forward(self, feats: torch.Tensor) -> torch.Tensor:
        n, _, h, w = feats.shape
        attn = torch.softmax(self.proj(feats).flatten(2), dim=-1)  # (N, K, h*w)
        ys, xs = torch.meshgrid(torch.linspace(-1, 1, h, device=feats.device),
                                torch.linspace(-1, 1, w, device=feats.device), indexing="ij")
        grid = torch.stack([xs.flatten(), ys.flatten()], dim=-1)  # (h*w, 2)
        return (attn @ grid).flatten(1)


class Pool(nn.Module):
    """(N, C, h, w) -> (N, out_dim): spatial-softmax keypoints or global average, then Linear."""

    def __init__(self, channels: int, out_dim: int, pool: str = "spatial_softmax"):
        super().__init__()
        if pool not in POOLS:
            raise ValueError(f"pool must be one of {POOLS}, got {pool!r}")
        self.keypoints = SpatialSoftmax(channels) if pool == "spatial_softmax" else None
        self.fc = nn.Linear(self.keypoints.out_dim if self.keypoints else channels, out_dim)

    def forward(self, feats: torch.Tensor) -> torch.Tensor:
        return self.fc(self.keypoints(feats) if self.keypoints is not None else feats.mean(dim=(2, 3)))


class StridedCNN(nn.Module):
    """Small strided CNN (CPU default): 32-64-128-128 channels, stride 2, GroupNorm, then ``pool``."""

    def __init__(self, out_dim: int = 128, widths=(32, 64, 128, 128), pool: str = "spatial_softmax"):
        super().__init__()
        layers, c = [], 3
        for w in widths:
            layers += [nn.Conv2d(c, w, 3, stride=2, padding=1), nn.GroupNorm(8, w), nn.ReLU(inplace=True)]
            c = w
        self.body = nn.Sequential(*layers)
        self.head = Pool(c, out_dim, pool)
        self.out_dim = out_dim

    def feature_map(self, x: torch.Tensor) -> torch.Tensor:
        """(N, 3, H, W) in [-1, 1] -> (N, C, H/16, W/16)."""
        return self.body(x)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.body(x))


class _BasicBlock(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.gn1 = nn.GroupNorm(cout // 16, cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.gn2 = nn.GroupNorm(cout // 16, cout)
        self.down = None
        if stride != 1 or cin != cout:
            self.down = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.GroupNorm(cout // 16, cout))

    def forward(self, x):
        y = torch.relu(self.gn1(self.conv1(x)))
        y = self.gn2(self.conv2(y))
        return torch.relu(y + (x if self.down is None else self.down(x)))


class ResNet18GN(nn.Module):
    """ResNet18 with GroupNorm in place of BatchNorm (Diffusion Policy's observer), plain torch."""

    def __init__(self, out_dim: int = 512, pool: str = "spatial_softmax"):
        super().__init__()
        self.stem = nn.Sequential(nn.Conv2d(3, 64, 7, 2, 3, bias=False), nn.GroupNorm(4, 64), nn.ReLU(inplace=True),
                                  nn.MaxPool2d(3, 2, 1))
        blocks, c = [], 64
        for w, s in ((64, 1), (128, 2), (256, 2), (512, 2)):
            blocks += [_BasicBlock(c, w, s), _BasicBlock(w, w, 1)]
            c = w
        self.layers = nn.Sequential(*blocks)
        self.head = Pool(512, out_dim, pool)
        self.out_dim = out_dim

    def feature_map(self, x):
        return self.layers(self.stem(x))

    def forward(self, x):
        return self.head(self.feature_map(x))


class PretrainedEncoder(nn.Module):
    """A frozen pretrained feature map (``robustbench_sf.policies.slotflow.backbones``) + trainable 1x1 conv,
    GroupNorm, ReLU, global average pool and Linear: the ablation's second backbone."""

    backbone_name = "efficientnet_lite0"

    def __init__(self, out_dim: int = 128, hidden: int = 128, pool: str = "spatial_softmax"):
        super().__init__()
        from robustbench_sf.policies.slotflow.backbones import make_backbone
        self.backbone = make_backbone(self.backbone_name)
        self.head = nn.Sequential(nn.Conv2d(self.backbone.out_channels, hidden, 1), nn.GroupNorm(8, hidden),
                                  nn.ReLU(inplace=True))
        self.fc = Pool(hidden, out_dim, pool)
        self.out_dim = out_dim

    def forward(self, x):
        with torch.no_grad():
            feats = self.backbone(x)
        return self.fc(self.head(feats))


IMAGE_ENCODERS = {"cnn": StridedCNN, "resnet18": ResNet18GN, "efficientnet_lite0": PretrainedEncoder}


def image_to_tensor(images: torch.Tensor) -> torch.Tensor:
    """uint8 (..., H, W, 3) -> float (..., 3, H, W) in [-1, 1]."""
    x = images.float().div(127.5).sub(1.0)
    return x.movedim(-1, -3)


class ObsEncoder(nn.Module):
    """(images (B, T, H, W, 3) uint8, states (B, T, D_q) normalised) -> (B, cond_dim).

    Each frame is encoded by the image encoder; the frame features and states of the T steps are
    concatenated and projected (the A2A/SlotFlow condition path)."""

    def __init__(self, n_obs_steps: int, encoder: str = "cnn", feat_dim: int = 128, state_dim: int = 7,
                 cond_dim: int = 512, pool: str = "spatial_softmax"):
        super().__init__()
        self.image = IMAGE_ENCODERS[encoder](out_dim=feat_dim, pool=pool)
        self.proj = nn.Sequential(nn.Linear(n_obs_steps * (feat_dim + state_dim), cond_dim), nn.Mish(),
                                  nn.Linear(cond_dim, cond_dim))
        self.cond_dim = cond_dim

    def frame_features(self, images: torch.Tensor) -> torch.Tensor:
        b, t = images.shape[:2]
        return self.image(image_to_tensor(images.flatten(0, 1))).view(b, t, -1)

    def forward(self, images: torch.Tensor, states: torch.Tensor) -> torch.Tensor:
        feats = torch.cat([self.frame_features(images), states], dim=-1)
        return self.proj(feats.flatten(1))

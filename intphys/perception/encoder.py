"""Image encoder: a ResNet-34 feature pyramid (pixelNeRF's "spatial encoder").

The maps before the first four pooling/stride stages of torchvision's ResNet-34
(stem conv at H/2, layer1 at H/4, layer2 at H/8, layer3 at H/16) are bilinearly
upsampled to the stem's size and concatenated: 64 + 64 + 128 + 256 = 512 channels.

ImageNet weights are read from a local file only (``weights=PATH``); nothing is ever
downloaded. Without a file the encoder starts from random initialisation.

Glossary: N images (frames x views), C feature channels, H x W image size, h x w
feature-map size (H/2 x W/2).
"""

from __future__ import annotations

from pathlib import Path

import torch
import torch.nn.functional as F
import torchvision
from torch import Tensor, nn

# torchvision's ImageNet normalisation: the weights expect it, random init does not mind.
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
_STAGE_CHANNELS = {"resnet18": (64, 64, 128, 256), "resnet34": (64, 64, 128, 256)}


class EncoderWeightsError(ValueError):
    """A local weights file is missing, unreadable, or does not fit the backbone."""


class PyramidEncoder(nn.Module):
    """ResNet feature pyramid.

    Args:
        backbone: ``resnet34`` (paper) or ``resnet18``.
        n_layers: how many pyramid levels to concatenate (1-4; paper 4).
        weights: optional path of a torchvision ImageNet state_dict for the backbone.
    """

    def __init__(self, backbone: str = "resnet34", n_layers: int = 4, weights: str | None = None):
        super().__init__()
        if backbone not in _STAGE_CHANNELS:
            raise ValueError(f"backbone={backbone!r}; allowed: {' | '.join(_STAGE_CHANNELS)}")
        if not 1 <= n_layers <= 4:
            raise ValueError(f"n_layers={n_layers}; allowed: 1..4")
        net = getattr(torchvision.models, backbone)(weights=None)
        if weights:
            load_backbone_weights(net, weights)
        self.n_layers = n_layers
        self.stem = nn.Sequential(net.conv1, net.bn1, net.relu)
        self.pool = net.maxpool
        self.stages = nn.ModuleList([net.layer1, net.layer2, net.layer3][: n_layers - 1])
        self.out_channels = sum(_STAGE_CHANNELS[backbone][:n_layers])
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, images: Tensor) -> Tensor:
        """images (N, 3, H, W) in [0, 1] -> features (N, C, ceil(H/2), ceil(W/2))."""
        if images.dim() != 4 or images.shape[1] != 3:
            raise ValueError(f"images must be (N, 3, H, W), got {tuple(images.shape)}")
        x = self.stem((images - self.mean) / self.std)
        feats = [x]
        x = self.pool(x)
        for stage in self.stages:
            x = stage(x)
            feats.append(x)
        size = feats[0].shape[-2:]
        ups = [feats[0]] + [F.interpolate(f, size=size, mode="bilinear", align_corners=True) for f in feats[1:]]
        return torch.cat(ups, 1)


def load_backbone_weights(net: nn.Module, path: str | Path) -> None:
    """Load a local torchvision state_dict into ``net``, checking every tensor's shape.

    The file may hold the state_dict itself or ``{"state_dict": ...}``. Keys the
    backbone lacks (e.g. a different classifier) are an error only if they collide in
    shape; keys the backbone needs but the file lacks are an error.
    """
    path = Path(path).expanduser()
    if not path.is_file():
        raise EncoderWeightsError(f"encoder weights file not found: {path} (perception.encoder.weights); "
                                  "give a local torchvision ResNet state_dict or null for random init")
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises several types for non-checkpoint files
        raise EncoderWeightsError(f"cannot read encoder weights {path}: {e}") from e
    if isinstance(state, dict) and "state_dict" in state and isinstance(state["state_dict"], dict):
        state = state["state_dict"]
    if not isinstance(state, dict) or not all(isinstance(v, torch.Tensor) for v in state.values()):
        raise EncoderWeightsError(f"encoder weights {path} is not a state_dict of tensors")
    own = net.state_dict()
    missing = [k for k in own if k not in state]
    wrong = [f"{k}: file {tuple(state[k].shape)} vs model {tuple(own[k].shape)}"
             for k in own if k in state and state[k].shape != own[k].shape]
    if wrong:
        raise EncoderWeightsError(f"encoder weights {path} do not fit the backbone "
                                  f"({len(wrong)} shape mismatches, e.g. {wrong[:3]})")
    if missing:
        raise EncoderWeightsError(f"encoder weights {path} lack {len(missing)} backbone tensors, "
                                  f"e.g. {missing[:3]}")
    net.load_state_dict({k: state[k] for k in own}, strict=True)

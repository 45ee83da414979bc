"""Image backbones: image batch (B, 3, H, W) float in [0, 1] -> global feature (B, F).

``BACKBONES[name](pretrained) -> (module, feature_dim)``. ResNet-18 is the paper's; ``small_cnn``
is a fast preset for CPU work and tests. ImageNet normalisation is applied inside the module.
Pretrained weights come from torchvision's weights API; offline that fails fast with
:class:`PretrainedWeightsUnavailable` (never hangs: a socket timeout bounds the attempt, and
``CVAE_RELOC_OFFLINE=1`` forbids any attempt).
"""

from __future__ import annotations

import hashlib
import logging
import os
import socket
from collections.abc import Callable

import torch
from torch import nn

logger = logging.getLogger(__name__)

__all__ = ["BACKBONES", "build_backbone", "PretrainedWeightsUnavailable", "backbone_fingerprint"]

_IMAGENET_MEAN = (0.485, 0.456, 0.406)
_IMAGENET_STD = (0.229, 0.224, 0.225)


class PretrainedWeightsUnavailable(RuntimeError):
    """Pretrained weights could not be obtained (offline machine, blocked network)."""


class _Normalize(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.register_buffer("mean", torch.tensor(_IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(_IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std


def _imagenet_state_dict(timeout_s: float = 30.0) -> dict:
    from torchvision.models import ResNet18_Weights

    weights = ResNet18_Weights.IMAGENET1K_V1
    cache = os.path.join(torch.hub.get_dir(), "checkpoints", os.path.basename(weights.url))
    if os.environ.get("CVAE_RELOC_OFFLINE", "") not in ("", "0") and not os.path.exists(cache):
        raise PretrainedWeightsUnavailable(
            f"pretrained ResNet-18 weights requested but CVAE_RELOC_OFFLINE is set and {cache} does not exist. "
            'Download them once on a machine with internet (python -c "import torchvision; '
            "torchvision.models.resnet18(weights='IMAGENET1K_V1')\") and copy the file there, or train without "
            "--pretrained."
        )
    previous = socket.getdefaulttimeout()
    socket.setdefaulttimeout(timeout_s)
    try:
        return weights.get_state_dict(progress=False, check_hash=True)
    except Exception as e:  # URLError, socket.timeout, HTTP errors, hash mismatch
        raise PretrainedWeightsUnavailable(
            f"could not obtain ImageNet ResNet-18 weights from {weights.url} ({type(e).__name__}: {e}). "
            f"This machine seems offline: place the file at {cache}, or train without --pretrained "
            "(a seeded random backbone is used)."
        ) from e
    finally:
        socket.setdefaulttimeout(previous)


class ResNet18Features(nn.Module):
    """torchvision ResNet-18 up to global average pooling: (B, 3, H, W) -> (B, 512)."""

    feature_dim = 512

    def __init__(self, pretrained: bool = False) -> None:
        super().__init__()
        from torchvision.models import resnet18

        net = resnet18(weights=None)
        if pretrained:
            net.load_state_dict(_imagenet_state_dict())
        net.fc = nn.Identity()
        self.norm = _Normalize()
        self.net = net

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(self.norm(x))


class SmallCNN(nn.Module):
    """Four stride-2 conv/BN/ReLU blocks (32-64-128-256) and global average pooling: -> (B, 256)."""

    feature_dim = 256

    def __init__(self, pretrained: bool = False) -> None:
        super().__init__()
        if pretrained:
            raise ValueError("the small_cnn backbone has no pretrained weights; use backbone='resnet18'")
        chans = [3, 32, 64, 128, 256]
        layers: list[nn.Module] = []
        for cin, cout in zip(chans[:-1], chans[1:]):
            layers += [
                nn.Conv2d(cin, cout, 3, stride=2, padding=1, bias=False),
                nn.BatchNorm2d(cout),
                nn.ReLU(inplace=True),
            ]
        self.norm = _Normalize()
        self.net = nn.Sequential(*layers, nn.AdaptiveAvgPool2d(1), nn.Flatten())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(self.norm(x))


BACKBONES: dict[str, Callable[[bool], nn.Module]] = {
    "resnet18": ResNet18Features,
    "small_cnn": SmallCNN,
}


def build_backbone(name: str, pretrained: bool = False, seed: int = 0) -> nn.Module:
    """Build a backbone; random initialisation is drawn from ``seed`` (CPU, independent of global RNG)."""
    if name not in BACKBONES:
        raise ValueError(f"unknown backbone {name!r}; choose one of {sorted(BACKBONES)}")
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return BACKBONES[name](pretrained)


def backbone_fingerprint(module: nn.Module) -> str:
    """SHA-1 of all parameters and buffers (CPU float32 bytes); identifies a rebuilt random backbone."""
    h = hashlib.sha1()
    for k, v in sorted(module.state_dict().items()):
        h.update(k.encode())
        h.update(v.detach().to("cpu", torch.float32).contiguous().numpy().tobytes())
    return h.hexdigest()

"""Checkpoints: one file with weights, config, normalisation and a format version.

Layout (a dict saved with ``torch.save``, loadable with ``weights_only=True``)::

    format: "cvae-reloc-checkpoint"   format_version: 1   kind: "cvae" | "bpn" | ...
    model_config: ModelConfig as a dict      init_kwargs: extra constructor arguments (JSON-able)
    state_dict: parameters and buffers (translation normalisation, feature statistics, noise)
    backbone_stored: bool    backbone_fingerprint: SHA-1 of the backbone weights
    meta: free-form JSON-able dict (training config, seed, diagnostics, ...)

A frozen, randomly initialised backbone is not stored: it is rebuilt from ``backbone_seed`` and
checked against the fingerprint, so a bundled checkpoint stays a few MB.
"""

from __future__ import annotations

import logging
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import torch
from torch import nn

from reloc.backbones import backbone_fingerprint
from reloc.config import ModelConfig

logger = logging.getLogger(__name__)

__all__ = [
    "save_checkpoint",
    "load_checkpoint",
    "CheckpointError",
    "MODEL_KINDS",
    "register_model_kind",
    "FORMAT",
    "FORMAT_VERSION",
]

FORMAT = "cvae-reloc-checkpoint"
FORMAT_VERSION = 1

MODEL_KINDS: dict[str, Callable[..., nn.Module]] = {}


class CheckpointError(ValueError):
    """A file is not a (compatible, intact) cvae-reloc checkpoint."""


def register_model_kind(kind: str, factory: Callable[..., nn.Module]) -> None:
    MODEL_KINDS[kind] = factory


def _ensure_kinds() -> None:
    if "cvae" not in MODEL_KINDS:
        from reloc.model import CVAE

        register_model_kind("cvae", CVAE)
    try:  # baselines register themselves on import
        import reloc.baselines  # noqa: F401
    except ImportError:
        pass


def _stores_backbone(config: ModelConfig) -> bool:
    return not (config.freeze_backbone and not config.pretrained)


def save_checkpoint(model: nn.Module, path: str | Path, meta: dict | None = None) -> Path:
    path = Path(path)
    config: ModelConfig = model.config
    stored = _stores_backbone(config)
    state = {k: v.detach().cpu() for k, v in model.state_dict().items() if stored or not k.startswith("backbone.")}
    blob = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "kind": model.kind,
        "model_config": config.to_dict(),
        "init_kwargs": dict(getattr(model, "init_kwargs", {}) or {}),
        "state_dict": state,
        "backbone_stored": stored,
        "backbone_fingerprint": backbone_fingerprint(model.backbone),
        "meta": _plain(meta or {}),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; a checkpoint is an ordinary file
    try:
        torch.save(blob, tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    logger.info("wrote checkpoint %s (%.1f MB)", path, path.stat().st_size / 1e6)
    return path


def _plain(meta: dict) -> dict:
    """JSON round trip: only plain types go into a checkpoint, so it loads with weights_only=True."""
    import json

    return json.loads(json.dumps(meta, default=str))


def read_checkpoint(path: str | Path) -> dict:
    """Load and validate the raw checkpoint dict (no model is built)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint not found: {path}")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        raise CheckpointError(
            f"{path} is not a readable cvae-reloc checkpoint (corrupt or wrong file): "
            f"{type(e).__name__}: {str(e)[:200]}"
        ) from e
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a cvae-reloc checkpoint (missing format tag {FORMAT!r})")
    version = blob.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise CheckpointError(
            f"{path} has checkpoint format version {version!r}; this cvae-reloc reads <= {FORMAT_VERSION}"
        )
    for key in ("kind", "model_config", "state_dict"):
        if key not in blob:
            raise CheckpointError(f"{path} is missing {key!r}")
    return blob


def load_checkpoint(path: str | Path, map_location: str | torch.device | None = None) -> nn.Module:
    """Rebuild a model from a checkpoint (in eval mode, on ``map_location`` or the CPU)."""
    blob = read_checkpoint(path)
    _ensure_kinds()
    kind = blob["kind"]
    if kind not in MODEL_KINDS:
        raise CheckpointError(f"{path}: unknown model kind {kind!r}; known: {sorted(MODEL_KINDS)}")
    try:
        config = ModelConfig.from_dict(blob["model_config"])
    except (TypeError, ValueError) as e:
        raise CheckpointError(f"{path}: invalid model config: {e}") from e
    model = MODEL_KINDS[kind](config, **blob.get("init_kwargs", {}))
    missing, unexpected = model.load_state_dict(blob["state_dict"], strict=False)
    if not blob.get("backbone_stored", True):
        missing = [k for k in missing if not k.startswith("backbone.")]
    if missing or unexpected:
        raise CheckpointError(
            f"{path}: weights do not match the {kind} architecture (missing {missing[:5]}, unexpected {unexpected[:5]})"
        )
    fp = blob.get("backbone_fingerprint")
    if fp is not None and backbone_fingerprint(model.backbone) != fp:
        raise CheckpointError(
            f"{path}: the rebuilt backbone (seed {config.backbone_seed}) differs from the one the model was trained with; "
            "torch/torchvision versions may initialise differently. Retrain or store the backbone."
        )
    model.eval()
    if map_location is not None:
        model.to(map_location)
    return model
